"""Shared fixtures: the repository root and the shared ToolWeb data beside it."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"
TOOLWEB = SHARED / "data" / "toolweb"


@pytest.fixture(scope="session")
def toolweb() -> Path:
    """The ToolWeb folder at ../shared/data/toolweb (CI lays shared/ beside the clone)."""
    if not (TOOLWEB / "hammer_1_3dwh.ply").is_file():
        pytest.fail(f"shared data missing: expected ToolWeb clouds under {TOOLWEB}")
    return TOOLWEB

"""Shared fixtures: the repository root and the shared ToolWeb data beside it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"
BENCHMARK_RUN = REPO_ROOT / "benchmarks" / "runs" / "2026-12-24"
"""The run of ``benchmarks/run_all.py`` behind docs/benchmarks.md, whose outputs some tests read."""
TOOLWEB = SHARED / "data" / "toolweb"


def benchmark_module(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` imported as a module (the folder is scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there while the script runs
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def toolweb() -> Path:
    """The ToolWeb folder at ../shared/data/toolweb (CI lays shared/ beside the clone)."""
    if not (TOOLWEB / "hammer_1_3dwh.ply").is_file():
        pytest.fail(f"shared data missing: expected ToolWeb clouds under {TOOLWEB}")
    return TOOLWEB


def builtin_model(name: str, n_points: int = 20_000):
    """Built-in tool ``name`` with its own parts and mass, positioned by its own (grasp, action) pair."""
    from affordance_core.model import build_tool_model
    from affordance_core.tools import BUILTIN_TOOLS

    tool = BUILTIN_TOOLS[name]
    return build_tool_model(tool.cloud(n_points=n_points), {p.label: p.superquadric for p in tool.parts},
                            tool.grasp_label, tool.action_label, mass_kg=tool.mass_kg)


def toolweb_model(name: str, mass_kg: float, task: str = "hammering"):
    """ToolWeb's ``name`` (``mug_1``) at its measured ``mass_kg``, positioned for ``task``'s most plausible pair."""
    from affordance_core import assembly

    tool = assembly.load(str(TOOLWEB / f"{name}_3dwh.ply"))
    return assembly.tool_pairs(tool, assembly.resolve_mass(tool, mass_kg=mass_kg), task=task).first_model


def worst_grip_turn_deg(world, model, params, seed: str) -> float:
    """The most a held tool turns in the grip over trial 0 of a task's ``world`` (its module: ``build_scene``,
    ``trial_setup``, ``run_trial``), degrees: the angle between the hand's (mocap) frame and the tool's, which
    coincide when the weld holds."""
    import numpy as np

    scene, worst = world.build_scene(model, params), [0.0]

    def watch(_, data):
        dot = min(1.0, abs(float(data.mocap_quat[0] @ data.xquat[scene.tool_body])))
        worst[0] = max(worst[0], 2.0 * float(np.degrees(np.arccos(dot))))

    world.run_trial(scene, world.trial_setup(seed, 0, params), watch)
    return worst[0]

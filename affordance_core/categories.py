"""Nail-depth categories (DESIGN.md): the four grades the human ratings use, and the depth edges between them."""

from __future__ import annotations

CATEGORY_NAMES = {1: "no good", 2: "slightly effective", 3: "good with effort", 4: "very good"}
"""Names of the depth categories (DESIGN.md), as the human ratings use them."""


def depth_category(depth_m: float) -> int:
    """DESIGN.md depth category: >= 10 mm 4 (very good), > 5 mm 3, > 1 mm 2, else 1 (no good)."""
    mm = round(depth_m * 1000.0, 6)  # 0.01 m is 10 mm, not 9.999...
    if mm >= 10.0:
        return 4
    if mm > 5.0:
        return 3
    if mm > 1.0:
        return 2
    return 1

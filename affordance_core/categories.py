"""Each task's categories: the four grades the human ratings use, and the edges of each task's outcome between
them (hammering's from DESIGN.md; lifting's and scooping's calibrated on ToolWeb's ratings)."""

from __future__ import annotations

CATEGORY_NAMES = {1: "no good", 2: "slightly effective", 3: "good with effort", 4: "very good"}
"""Names of the categories (DESIGN.md), as the human ratings use them."""

SHARE_EDGES = (0.025, 0.775, 0.875)
"""Lifting's category edges of the mean share of the pancake's mass lifted clear over the trials: more than the
first is 2, the second 3, the third 4. Chosen with ``lifting.SceneParams.clear_m`` on ToolWeb's ratings by best
exact agreement (benchmarks/task_calibration.py; held out by family in docs/benchmarks.md)."""
GRAINS_EDGES = (0.5, 2.5, 30.5)
"""Scooping's category edges of the mode, grains held: more than the first is 2, the second 3, the third 4.
Chosen on ToolWeb's ratings by best exact agreement (benchmarks/task_calibration.py; held out by family in
docs/benchmarks.md), in version 7's world, where the wrist levels the tool in a box 5 grains deep. Until simulator
version 4 frying pans held more than bowls and the choice fell back to calling almost every tool 1; in version 4
the edges were 1.5, 2.5 and 12.5 in the box 5 grains wide, in version 5 1.5, 2.5 and 3.5 and in version 6 0.5, 2.5
and 3.5, in the box 7 wide and 3 grains deep."""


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


def share_category(share: float) -> int:
    """Lifting's category of a (mean) share lifted (``SHARE_EDGES``)."""
    return 1 + int(sum(share > edge for edge in SHARE_EDGES))


def grains_category(grains: float) -> int:
    """Scooping's category of a mode of grains held (``GRAINS_EDGES``)."""
    return 1 + int(sum(grains > edge for edge in GRAINS_EDGES))

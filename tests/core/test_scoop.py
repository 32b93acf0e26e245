"""The scoop worked out by hand: an open part's capacity below its rim, mouth up, on shapes whose answer is known
and on ToolWeb's bowls, spoons and bottles."""

import math

import numpy as np

from affordance_core import scoop, shells
from affordance_core.superquadric import Superquadric
from tests.conftest import toolweb_model

BALL = Superquadric(a1=0.08, a2=0.08, a3=0.08, e1=1.0, e2=1.0)


def bare_where(sq: Superquadric, bare) -> np.ndarray:
    """The (eta, omega) grid's covered cells: every cell but those whose centre ``bare`` picks."""
    centres = shells.probes(sq)[0]
    return ~bare(centres)


def test_a_ball_open_at_the_top_holds_its_lower_half():
    covered = bare_where(BALL, lambda c: c[..., 2] > 0.0)
    held = scoop.held_volume_m3(BALL, covered)
    assert math.isclose(held, 2.0 / 3.0 * math.pi * 0.08 ** 3, rel_tol=0.03)
    assert math.isclose(held / scoop.grain_volume_m3(), 0.5 * (0.08 / scoop.GRAIN_RADIUS_M) ** 3, rel_tol=0.03)


def test_the_rim_is_the_lowest_hole_a_grain_passes():
    # A cap cut off at 0.6 of the radius, and a hole in the side below it of one cell: far smaller than a grain.
    cap = bare_where(BALL, lambda c: c[..., 2] > 0.6 * 0.08)
    side = cap.copy()
    centres = shells.probes(BALL)[0]
    low = np.unravel_index(np.argmin(np.where(cap, np.abs(centres[..., 2]), np.inf)), cap.shape)
    side[low] = False
    assert math.pi * scoop.GRAIN_RADIUS_M ** 2 > np.linalg.norm(shells.cell_areas(BALL)[low])
    assert scoop.passing_holes(BALL, side).sum() == (~cap).sum()
    assert scoop.held_volume_m3(BALL, side) == scoop.held_volume_m3(BALL, cap) > 0.8 * BALL.volume
    # The same hole a grain's size or more lowers the rim to itself.
    wide = cap & ~bare_where(BALL, lambda c: (np.abs(c[..., 2]) < 0.02) & (c[..., 0] > 0.06))
    assert scoop.held_volume_m3(BALL, wide) < 0.6 * BALL.volume


def test_a_hole_across_the_longitudes_seam_is_one_hole():
    # A hole of two cells, one each side of omega = +-pi: too small apart, a grain's size together.
    sq = Superquadric(a1=0.08, a2=0.08, a3=0.08)
    covered = np.ones((shells.N_ETA, shells.N_OMEGA), bool)
    covered[7:9, 0] = covered[7:9, -1] = False
    area = np.linalg.norm(shells.cell_areas(sq), axis=-1)
    assert area[7:9, 0].sum() < math.pi * scoop.GRAIN_RADIUS_M ** 2 <= area[7:9, [0, -1]].sum()
    assert scoop.passing_holes(sq, covered).sum() == 4


def test_a_closed_part_holds_nothing():
    covered = np.ones((shells.N_ETA, shells.N_OMEGA), bool)
    assert scoop.held_volume_m3(BALL, covered) == 0.0


def test_toolweb_bowls_hold_more_than_spoons_and_bottles_hold_nothing(toolweb):
    bowl = scoop.capacity_grains(toolweb_model("bowl_5", 0.2694, "scooping_grains"))
    spoon = scoop.capacity_grains(toolweb_model("spoon_1", 0.0407, "scooping_grains"))
    bottle = scoop.capacity_grains(toolweb_model("bottle_1", 0.2, "scooping_grains"))
    assert bowl > 50.0 > 1.0 > spoon > 0.1
    assert bottle == 0.0


def test_the_ideal_scoop_fills_a_bowl_but_not_a_pan_that_rests_on_the_box_walls(toolweb):
    """A pan wider than the box holds litres below its rim, but rests on the walls above the grains, so its ideal
    scoop is next to nothing; a bowl dips in and fills; a closed bottle holds nothing."""
    bowl = toolweb_model("bowl_5", 0.2694, "scooping_grains")
    pan = toolweb_model("fyingpan_1", 0.9676, "scooping_grains")
    assert scoop.ideal_scoop_grains(bowl) > 50.0
    assert scoop.capacity_grains(pan) > 100.0 > 1.0 > scoop.ideal_scoop_grains(pan)
    assert scoop.ideal_scoop_grains(toolweb_model("bottle_1", 0.2, "scooping_grains")) == 0.0
    where = scoop.layout(bowl)
    assert scoop.ideal_scoop_grains(bowl, where=where) == scoop.ideal_scoop_grains(bowl)
    assert where.elbow_m[2] > where.fill_m  # the elbow above the grains, the bowl below it


def test_scooping_rows_from_before_the_ideal_scoop_are_carried_over_not_simulated(toolweb):
    """Scooping's base keys name the ideal scoop (version 1); a row keyed before it (version 0, no features
    named) is of an earlier version of the same simulator, which ``generate`` carries over with its trials."""
    from affordance_core import rows

    mug = toolweb_model("mug_1", 0.36, "scooping_grains")
    key = rows.base_key(mug, "scooping_grains")
    assert rows.features_version("scooping_grains") == 1 and rows.features_version("lifting_pancake") == 0
    assert rows.base_key(mug, "scooping_grains", 0) in rows.earlier_base_keys(mug, "scooping_grains")
    assert key not in rows.earlier_base_keys(mug, "scooping_grains")
    assert rows.earlier_base_keys(mug, "lifting_pancake") == set()


def test_the_ideal_scoop_is_worked_out_only_for_scooping(toolweb):
    """Only scooping's predictors read it; other tasks' rows leave it null, as rows stored before it."""
    from affordance_core.features import feature_row

    bowl = toolweb_model("bowl_5", 0.2694, "scooping_grains")
    assert feature_row(bowl, "hammering")["scoop_grains"] is None
    assert feature_row(bowl, "scooping_grains")["scoop_grains"] == feature_row(bowl)["scoop_grains"] > 50.0

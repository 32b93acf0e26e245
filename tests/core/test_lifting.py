"""The lifting task: how the tool is held, the jab and the lift, a compiled world that steps without warnings,
a spatula that lifts the pancake where a bottle pushes it, seeded trials."""

import mujoco
import numpy as np
import pytest

from affordance_core import assembly, lifting
from affordance_core.categories import SHARE_EDGES, share_category
from affordance_core.arm import axis_rotation
from affordance_core.task import get_task
from tests.conftest import toolweb_model, worst_grip_turn_deg

LIFTING = get_task("lifting_pancake")


@pytest.fixture(scope="module")
def spatula():
    tool = assembly.load("spatula")
    return assembly.tool_pairs(tool, assembly.resolve_mass(tool)).first_model


@pytest.fixture(scope="module")
def bottle(toolweb):
    return toolweb_model("bottle_1", 0.1219, "lifting_pancake")


def slide(ahead_m: float, left_m: float, p: lifting.SceneParams) -> tuple[float, float]:
    """Where the hand stops and its top speed, for a pancake held still ``ahead_m`` ahead."""
    slid, speed, top = 0.0, 0.0, 0.0
    for _ in range(5000):
        speed = lifting.jab_speed_m_s(speed, ahead_m - slid, left_m - slid, p.timestep_s, p)
        assert speed >= 0.0
        top = max(top, speed)
        if speed == 0.0:
            break
        slid += speed * p.timestep_s
    return slid, top


def test_the_jab_stops_under_the_pancake_or_where_the_slide_runs_out():
    p = lifting.SceneParams()
    stopped, top = slide(0.15, 1.0, p)
    assert stopped == pytest.approx(0.15, abs=0.003) and top == pytest.approx(p.jab_speed_m_s)
    stopped, top = slide(0.03, 1.0, p)  # too near to reach top speed
    assert stopped == pytest.approx(0.03, abs=0.003) and top < p.jab_speed_m_s
    assert slide(1.0, 0.2, p)[0] == pytest.approx(0.2, abs=0.003)  # a pancake pushed away is followed so far
    assert lifting.rise_m(-0.1, p) == 0.0 and lifting.rise_m(100.0, p) == p.lift_m
    assert lifting.rise_m(0.1, p) == pytest.approx(0.1 * p.lift_speed_m_s)


def test_the_action_part_lies_flat_leads_and_is_lowest(spatula):
    scene = LIFTING.build_scene(spatula)
    p = scene.params
    assert p.min_tilt_rad <= scene.tilt_rad <= p.max_tilt_rad
    np.testing.assert_allclose(scene.level @ scene.level.T, np.eye(3), atol=1e-12)
    # Level, the blade's thickness is its height and it points the way from the handle.
    flat = scene.action_vertices_m @ scene.level.T
    assert np.ptp(flat[:, 2]) == pytest.approx(2 * spatula.parts[spatula.action_label].a1, rel=0.05)
    handle = spatula.parts[spatula.grasp_label].centroid @ scene.level.T
    assert (scene.action_centre_m @ scene.level.T)[0] > handle[0]
    tipped = axis_rotation(1, scene.tilt_rad) @ scene.level
    action, every = scene.action_vertices_m @ tipped.T, scene.tool_vertices_m @ tipped.T
    assert action[:, 0].max() == pytest.approx(every[:, 0].max())  # the blade in front
    assert action[:, 2].min() <= every[:, 2].min() + 0.001  # and lowest
    front = action[action[:, 0] > action[:, 0].max() - 0.002]
    assert front[:, 2].min() == pytest.approx(action[:, 2].min(), abs=0.0005)  # its front edge meets the pan
    assert scene.travel_m > p.approach_gap_m + 2.0 * p.pancake_radius_m


def test_a_spoon_tips_until_the_rim_of_its_bowl_is_on_the_pan(toolweb, spatula):
    """A bowl's front curves up from its belly: at the blade's 5 degrees its rim stands 7 mm off the pan, above
    the pancake's spheres' centres, and rides over the pancake. Tipped as a person tips it, the rim is the
    leading edge."""
    spoon = toolweb_model("tablespoon_1", 0.0925, "lifting_pancake")
    scene, blade = LIFTING.build_scene(spoon), LIFTING.build_scene(spatula)
    p = scene.params

    def edge_height_m(scene, tilt_rad: float) -> float:
        action = scene.action_vertices_m @ (axis_rotation(1, tilt_rad) @ scene.level).T
        front = action[action[:, 0] >= action[:, 0].max() - p.sphere_radius_m]
        return float(front[:, 2].min() - action[:, 2].min())

    assert blade.tilt_rad == pytest.approx(p.min_tilt_rad)
    assert edge_height_m(scene, p.min_tilt_rad) > p.sphere_radius_m
    assert p.min_tilt_rad < scene.tilt_rad < p.max_tilt_rad
    assert edge_height_m(scene, scene.tilt_rad) <= p.edge_height_m


def test_a_light_tool_held_in_the_hand_does_not_give_under_the_pancake(toolweb):
    """MuJoCo's weld pulls with an acceleration: a 4 g chopstick welded alone turned 30 degrees in the grip
    under the 40 g pancake. Carried by the hand, it turns by less than a degree."""
    stick = toolweb_model("chopstick_1", 0.0038, "lifting_pancake")
    held = lifting.SceneParams()
    assert held.hand_held and worst_grip_turn_deg(lifting, stick, held, "stick") < 1.0
    assert worst_grip_turn_deg(lifting, stick, lifting.SceneParams(hand_held=False), "stick") > 10.0


def test_the_world_compiles_and_steps_without_warnings(spatula):
    scene = LIFTING.build_scene(spatula)
    assert len(scene.pancake_geoms) == len(lifting._pancake_lattice(scene.params)) == 97
    data = mujoco.MjData(scene.model)
    mujoco.mj_step(scene.model, data, nstep=50)
    assert not data.warning.number.any() and np.isfinite(data.qpos).all()
    # The pancake lies where it was laid, on the pan.
    np.testing.assert_allclose(data.geom_xpos[scene.pancake_geoms, 2], scene.params.sphere_radius_m, atol=0.001)


def test_a_spatula_lifts_the_pancake_a_bottle_does_not_and_trials_repeat(spatula, bottle):
    lifted = LIFTING.simulate(spatula, 2, seed="test")
    assert lifted.statuses == ("ok", "ok") and lifted.score >= 0.5 and lifted.category == share_category(lifted.score)
    pushed = LIFTING.simulate(bottle, 1, seed="test")
    assert pushed.statuses == ("ok",) and pushed.score == 0.0 and pushed.category == 1
    again = LIFTING.simulate(bottle, 1, seed="test")
    assert again.outcomes == pushed.outcomes
    assert lifted.to_dict().keys() == {"mean_share", "category", "trials_share", "trial_status"}


def test_categories_follow_the_stated_edges():
    low, mid, high = SHARE_EDGES
    assert [share_category(s) for s in (0.0, low + 0.01, mid + 0.01, high + 0.01)] == [1, 2, 3, 4]
    assert f"> {high:g}: 4" in LIFTING.edges and LIFTING.shown(0.75) == "75 %"

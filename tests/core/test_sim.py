"""The hammering simulator, in the manner of mujoco_menagerie's model tests: compile, step, no warnings,
then physics (energy, dt convergence), determinism, scoring and every trial status."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from affordance_core import sim
from affordance_core.model import build_tool_model
from affordance_core.tools import BUILTIN_TOOLS

N_TRIALS = 10


def built_in_model(name):
    tool = BUILTIN_TOOLS[name]
    return build_tool_model(tool.cloud(n_points=20_000), {p.label: p.superquadric for p in tool.parts},
                            tool.grasp_label, tool.action_label, mass_kg=tool.mass_kg)


@pytest.fixture(scope="module")
def models():
    return {name: built_in_model(name) for name in ("hammer", "pencil", "fryingpan")}


@pytest.fixture(scope="module")
def results(models):
    return {name: sim.simulate_trials(model, N_TRIALS, seed=f"builtin-{name}") for name, model in models.items()}


@pytest.mark.parametrize("name", ["hammer", "pencil", "fryingpan"])
def test_scene_compiles_with_one_convex_mesh_per_part_and_the_tools_mass(models, name):
    model = models[name]
    scene = sim.build_scene(model)
    m = scene.model
    assert len(scene.tool_geoms) == len(model.parts)
    assert all(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in scene.tool_geoms)
    assert m.body_subtreemass[scene.tool_body] == pytest.approx(model.mass_kg, rel=1e-9)
    nail = m.body("nail").id
    assert m.body_mass[nail] == pytest.approx(0.1)
    slide = m.joint("nail_slide").id
    assert m.dof_frictionloss[m.jnt_dofadr[slide]] == pytest.approx(sim.SceneParams().nail_friction_n)
    assert m.dof_damping[m.jnt_dofadr[slide]] == pytest.approx(40.0)
    # contacts are stiff: the time constant is set for the shortest step (refsafe raises it to 2 steps)
    assert m.geom_solref[scene.tool_geoms[0], 0] <= 2 * scene.params.timestep_s


@pytest.mark.parametrize("name", ["hammer", "pencil", "fryingpan"])
def test_built_ins_strike_the_nail_with_no_mujoco_warning(results, name):
    # run_trial marks any MuJoCo warning or NaN as "unstable"
    assert results[name].statuses == ("ok",) * N_TRIALS


def test_the_hammer_beats_the_pencil_by_a_wide_margin(results):
    hammer, pencil = results["hammer"], results["pencil"]
    assert hammer.mode_m >= 0.002
    assert pencil.mode_m == 0.0 and pencil.category == 1
    assert np.mean(hammer.depths_m) > 20 * np.mean(pencil.depths_m)
    assert max(pencil.depths_m) < 0.001


@pytest.mark.parametrize("name", ["hammer", "pencil", "fryingpan"])
def test_no_depth_beyond_the_energy_the_swing_supplies(models, results, name):
    # Work of the torque and of gravity up to the blow, plus gravity after it, bounds the friction's work.
    model, g = models[name], 9.81
    com_x, com_z = model.center_of_mass_m[0], model.center_of_mass_m[2]
    radius = math.hypot(com_x, com_z)
    phase = math.atan2(com_x, com_z)
    for trial in results[name].trials:
        s = trial.setup
        start_height = radius * math.cos(s.start_angle_rad + phase)  # of the COM over the pivot
        # torque up to the blow; gravity from the start down to the COM's lowest possible point
        work = (s.torque_n_m * (trial.contact_angle_rad - s.start_angle_rad)
                + model.mass_kg * g * (start_height + radius))
        assert 0.0 < trial.depth_m * sim.SceneParams().nail_friction_n <= work


def test_trials_are_deterministic_bit_for_bit(models, results):
    again = sim.simulate_trials(models["hammer"], N_TRIALS, seed="builtin-hammer")
    assert again.depths_m == results["hammer"].depths_m
    assert again.statuses == results["hammer"].statuses
    other = sim.simulate_trials(models["hammer"], 2, seed="another-variant")
    assert other.depths_m != results["hammer"].depths_m[:2]


def test_trial_draws_depend_on_the_variant_and_trial_only():
    a, b = sim.trial_setup("v1", 0), sim.trial_setup("v1", 0)
    assert a == b
    assert sim.trial_setup("v1", 1) != a and sim.trial_setup("v2", 0) != a
    p = sim.SceneParams()
    assert p.start_angle_rad[0] <= a.start_angle_rad <= p.start_angle_rad[1]
    assert abs(a.torque_n_m - p.torque_n_m) <= p.torque_jitter * p.torque_n_m
    assert all(abs(o) <= j for o, j in zip(a.pivot_offset_m, p.pivot_jitter_m))


def test_depth_converges_as_the_timestep_shrinks(models):
    model, base = models["hammer"], sim.SceneParams()
    fine = dataclasses.replace(base, timestep_s=base.timestep_s / 4, min_timestep_s=base.min_timestep_s / 4,
                               step_travel_m=base.step_travel_m / 4)
    coarse_depths = sim.simulate_trials(model, 3, seed="dt", params=base).depths_m
    fine_depths = sim.simulate_trials(model, 3, seed="dt", params=fine).depths_m
    np.testing.assert_allclose(coarse_depths, fine_depths, rtol=0.05, atol=1e-4)


def test_a_tool_placed_too_far_from_the_nail_misses(models):
    scene = sim.build_scene(models["hammer"])
    far = dataclasses.replace(scene, pivot_m=scene.pivot_m - np.array([0.15, 0.0, 0.0]))
    trial = sim.run_trial(far, sim.trial_setup("far", 0))
    assert trial.status == "miss" and trial.depth_m == 0.0 and math.isnan(trial.contact_time_s)
    assert trial.simulated_s < 2.0  # stopped early once the tool stalled on the table


def test_an_absurd_torque_is_unstable_not_a_depth(models):
    scene = sim.build_scene(models["hammer"])
    setup = dataclasses.replace(sim.trial_setup("boom", 0), torque_n_m=1e300)
    trial = sim.run_trial(scene, setup)
    assert trial.status == "unstable" and trial.depth_m == 0.0


def test_trial_status_paths():
    assert sim.trial_status(0.004, touched=True, unstable=False) == "ok"
    assert sim.trial_status(0.0, touched=False, unstable=False) == "miss"
    assert sim.trial_status(-0.001, touched=True, unstable=False) == "negative"
    assert sim.trial_status(0.004, touched=True, unstable=True) == "unstable"
    assert sim.trial_status(float("nan"), touched=True, unstable=False) == "unstable"
    assert set(sim.TRIAL_STATUSES) == {"ok", "miss", "negative", "unstable"}


def test_the_trial_ends_early_once_the_nail_has_stopped(results):
    trial = results["hammer"].trials[0]
    assert trial.simulated_s < trial.contact_time_s + 0.5


def test_mjcf_saves_and_reloads(models, tmp_path):
    xml = sim.save_mjcf(models["hammer"], tmp_path / "hammer.xml")
    reloaded = mujoco.MjModel.from_xml_path(str(tmp_path / "hammer.xml"))
    scene = sim.build_scene(models["hammer"])
    assert "<mujoco" in xml
    assert (reloaded.nbody, reloaded.ngeom, reloaded.nmesh) == (scene.model.nbody, scene.model.ngeom, scene.model.nmesh)


@pytest.mark.parametrize("depths_mm, n_trials, expected_mm", [
    ([3.2, 3.4, 2.9, 7.0, 3.1], None, 3),            # 3.2, 3.4, 3.1 share the 3 mm bin; 2.9 rounds to 3 too
    ([12.6, 12.4, 13.4, 12.7, 1.0], None, 13),       # bins 13, 12, 13, 13, 1
    ([0.0] * 10, None, 0),                           # all zero
    ([], 10, 0),                                     # every trial missing
    ([5.0, 5.0, 8.0, 8.0], None, 5),                 # a tie goes to the smallest bin
    ([9.0, 9.0, 9.0], 10, 0),                        # seven missing trials count 0
    ([-4.0, -4.0, -4.0, 6.0, 6.0], None, 0),         # negative depths count 0
    ([float("nan"), float("nan"), 2.0], None, 0),    # failed (non-finite) trials count 0
    ([0.9999, 1.0001, 1.4, 2.6], None, 1),           # epsilon binning around 1 mm
])
def test_mode_with_epsilon_one_millimetre(depths_mm, n_trials, expected_mm):
    mode = sim.mode_depth_m([d / 1000.0 for d in depths_mm], n_trials)
    assert mode == pytest.approx(expected_mm / 1000.0, abs=1e-12)


@pytest.mark.parametrize("depth_mm, category", [
    (25.0, 4), (10.0, 4), (9.0, 3), (6.0, 3), (5.0, 2), (2.0, 2), (1.0, 1), (0.0, 1),
])
def test_depth_categories(depth_mm, category):
    assert sim.depth_category(depth_mm / 1000.0) == category


def test_results_score_their_trials(results):
    for result in results.values():
        assert result.mode_m == sim.mode_depth_m(result.depths_m, N_TRIALS)
        assert result.category == sim.depth_category(result.mode_m)
        assert len(result.depths_m) == len(result.statuses) == N_TRIALS


def test_calibrated_classes_land_in_their_categories(results):
    # the calibration's class ranges: real hammers and pans drive the nail well, pencils don't
    assert results["hammer"].category >= 3
    assert results["fryingpan"].category >= 3
    assert results["pencil"].category == 1

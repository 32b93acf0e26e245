"""The hammering simulator, in the manner of mujoco_menagerie's model tests: compile, step, no warnings,
then physics (the arm and its muscle, energy, dt convergence, aim), determinism, scoring and every trial status."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from affordance_core import arm, hammering
from affordance_core.task import get_task
from affordance_core.trials import TRIAL_STATUSES, binned_mode
from affordance_core.categories import depth_category
from tests.conftest import builtin_model

N_TRIALS = 10
HAMMERING = get_task("hammering")


@pytest.fixture(scope="module")
def models():
    return {name: builtin_model(name) for name in ("hammer", "pencil", "fryingpan")}


@pytest.fixture(scope="module")
def results(models):
    return {name: HAMMERING.simulate(model, N_TRIALS, seed=f"builtin-{name}") for name, model in models.items()}


@pytest.mark.parametrize("name", ["hammer", "pencil", "fryingpan"])
def test_scene_compiles_with_one_convex_mesh_per_part_and_the_tools_mass(models, name):
    model = models[name]
    scene = hammering.build_scene(model)
    m = scene.model
    assert len(scene.tool_geoms) == len(model.parts)
    assert all(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in scene.tool_geoms)
    assert m.body_subtreemass[scene.tool_body] == pytest.approx(model.mass_kg, rel=1e-9)
    nail = m.body("nail").id
    assert m.body_mass[nail] == pytest.approx(hammering.nail_mass_kg())
    assert 0.004 < hammering.nail_mass_kg() < 0.0055  # an 8d common nail: about 100 to the pound
    forearm, hand = scene.arm_bodies
    people = arm.Arm()
    assert m.body_mass[forearm] + m.body_mass[hand] == pytest.approx(people.mass_kg)
    assert people.mass_kg == pytest.approx(0.0223 * 73.0)  # de Leva: forearm 1.62%, hand 0.61% of body mass
    slide = m.joint("nail_slide").id
    assert m.dof_frictionloss[m.jnt_dofadr[slide]] == pytest.approx(hammering.SceneParams().nail_friction_n)
    assert m.dof_damping[m.jnt_dofadr[slide]] == pytest.approx(40.0)
    # contacts are stiff: the time constant is set for the shortest step (refsafe raises it to 2 steps)
    assert m.geom_solref[scene.tool_geoms[0], 0] <= 2 * scene.params.timestep_s


@pytest.mark.parametrize("name", ["hammer", "pencil", "fryingpan"])
def test_built_ins_strike_the_nail_with_no_mujoco_warning(results, name):
    # run_trial marks any MuJoCo warning or NaN as "unstable"; a pencil's point misses a 7 mm head at times
    assert "unstable" not in results[name].statuses
    if name != "pencil":
        assert results[name].statuses == ("ok",) * N_TRIALS


def test_the_hammer_beats_the_pencil_by_a_wide_margin(results):
    hammer, pencil = results["hammer"], results["pencil"]
    assert hammer.score >= 0.002
    assert pencil.score == 0.0 and pencil.category == 1
    assert np.mean(hammer.outcomes) > 20 * np.mean(pencil.outcomes)
    assert max(pencil.outcomes) < 0.001


@pytest.mark.parametrize("name", ["hammer", "pencil", "fryingpan"])
def test_no_depth_beyond_the_energy_the_arm_supplies(models, results, name):
    # The muscle's work up to the blow (at most its peak torque over the arc) and gravity's on the arm and tool
    # (at most their weight over twice their reach) bound the friction's work.
    scene, g = hammering.build_scene(models[name]), 9.81
    people = scene.params.arm
    reach = max(scene.tool_radius_m, people.elbow_to_grip_m)
    for trial in results[name].trials:
        s = trial.setup
        if trial.status != "ok":
            continue
        swept = trial.contact_angle_rad - (scene.contact_angle_rad - s.swing_arc_rad)
        work = s.peak_torque_n_m * swept + (models[name].mass_kg + people.mass_kg) * g * 2 * reach
        assert 0.0 <= trial.depth_m * scene.params.nail_friction_n <= work


def test_hill_torque_falls_with_speed_as_hills_hyperbola():
    t0, w_max, k = 50.0, 15.0, 0.25
    assert arm.hill_torque_n_m(0.0, t0, w_max, k)[0] == t0
    assert arm.hill_torque_n_m(w_max, t0, w_max, k) == (0.0, 0.0)
    assert arm.hill_torque_n_m(-1.0, t0, w_max, k)[0] == t0
    a, b = k * t0, k * w_max
    for w in (0.5, 3.0, 7.5, 12.0):
        torque, slope = arm.hill_torque_n_m(w, t0, w_max, k)
        assert (torque + a) * (w + b) == pytest.approx((t0 + a) * b)  # Hill (1938)
        up, down = arm.hill_torque_n_m(w + 1e-6, t0, w_max, k)[0], arm.hill_torque_n_m(w - 1e-6, t0, w_max, k)[0]
        numeric = (up - down) / 2e-6
        assert slope == pytest.approx(numeric, rel=1e-5)
    assert arm.hill_torque_n_m(7.5, t0, w_max, k)[0] < 0.5 * t0 * (1 - 7.5 / w_max)  # below a straight line


def test_a_light_tool_moves_at_the_arms_speed_and_a_heavy_one_slows_it(results):
    top = hammering.SceneParams().arm.max_speed_rad_s
    speed = {name: np.nanmedian([t.contact_speed_rad_s for t in r.trials]) for name, r in results.items()}
    # a 4 g pencil swings at the speed of the arm alone: about two thirds of the muscle's top speed, which the
    # forearm and hand's own inertia and a 60-80 degree arc allow; a 1.2 kg pan slows the arm by a third
    assert 0.6 * top < speed["pencil"] < top
    assert speed["fryingpan"] < speed["hammer"] < 0.8 * speed["pencil"]


def test_a_wild_aim_glances_off_or_misses_where_a_persons_aim_hits_the_face(models):
    model, params = models["hammer"], hammering.SceneParams()
    aimed = HAMMERING.simulate(model, 20, seed="aim", params=params)
    wild = HAMMERING.simulate(model, 20, seed="aim", params=dataclasses.replace(params, aim_sd_m=(0.03, 0.03)))
    typical = np.median(aimed.outcomes)
    assert all(abs(d - typical) < 0.25 * typical for d in aimed.outcomes)  # the 25 mm face takes every blow
    poor = [d < 0.5 * typical for d in wild.outcomes]
    assert 3 <= sum(poor) < 20  # off the head's edge, or past it onto the handle


def test_trials_are_deterministic_bit_for_bit(models, results):
    again = HAMMERING.simulate(models["hammer"], N_TRIALS, seed="builtin-hammer")
    assert again.outcomes == results["hammer"].outcomes
    assert again.statuses == results["hammer"].statuses
    other = HAMMERING.simulate(models["hammer"], 2, seed="another-variant")
    assert other.outcomes != results["hammer"].outcomes[:2]


def test_trial_draws_depend_on_the_variant_and_trial_only():
    a, b = hammering.trial_setup("v1", 0), hammering.trial_setup("v1", 0)
    assert a == b
    assert hammering.trial_setup("v1", 1) != a and hammering.trial_setup("v2", 0) != a
    p = hammering.SceneParams()
    draws = [hammering.trial_setup("v1", i) for i in range(2000)]
    assert all(p.swing_arc_rad[0] <= s.swing_arc_rad <= p.swing_arc_rad[1] for s in draws)
    assert all(abs(s.peak_torque_n_m - p.arm.peak_torque_n_m) <= p.effort_jitter * p.arm.peak_torque_n_m for s in draws)
    aim = np.array([s.aim_offset_m for s in draws])
    np.testing.assert_allclose(aim.std(axis=0), p.aim_sd_m, rtol=0.1)
    np.testing.assert_allclose(aim.mean(axis=0), 0.0, atol=0.0005)


def test_depth_converges_as_the_timestep_shrinks(models):
    model, base = models["hammer"], hammering.SceneParams()
    fine = dataclasses.replace(base, timestep_s=base.timestep_s / 4, min_timestep_s=base.min_timestep_s / 4,
                               step_travel_m=base.step_travel_m / 4)
    coarse_depths = HAMMERING.simulate(model, 3, seed="dt", params=base).outcomes
    fine_depths = HAMMERING.simulate(model, 3, seed="dt", params=fine).outcomes
    np.testing.assert_allclose(coarse_depths, fine_depths, rtol=0.05, atol=1e-4)


def test_a_tool_placed_too_far_from_the_nail_misses(models):
    scene = hammering.build_scene(models["hammer"])
    short = np.array([0.15, 0.0, 0.0])
    far = dataclasses.replace(scene, pivot_m=scene.pivot_m - short, tool_base_m=scene.tool_base_m - short)
    trial = hammering.run_trial(far, hammering.trial_setup("far", 0))
    assert trial.status == "miss" and trial.depth_m == 0.0 and math.isnan(trial.contact_time_s)
    assert trial.simulated_s < 2.0  # stopped once the swing went past the nail


def test_the_tool_is_held_until_the_blow_then_carries_its_own_momentum(models):
    scene = hammering.build_scene(models["hammer"])
    setup = hammering.trial_setup("grip", 0)
    held = []

    def record(m, d):
        held.append((d.time, bool(d.eq_active[scene.grip]), np.linalg.norm(d.xpos[scene.tool_body]
                                                                          - d.xpos[scene.arm_bodies[1]])))

    trial = hammering.run_trial(scene, setup, observer=record)
    before = [gap for t, active, gap in held if t < trial.contact_time_s]
    assert all(active for t, active, _ in held if t < trial.contact_time_s)
    assert not any(active for t, active, _ in held if t > trial.contact_time_s)
    assert np.ptp(before) < 1e-4  # the weld holds the tool in the hand within 0.1 mm through the swing


def test_an_absurd_torque_is_unstable_not_a_depth(models):
    scene = hammering.build_scene(models["hammer"])
    setup = dataclasses.replace(hammering.trial_setup("boom", 0), peak_torque_n_m=1e300)
    trial = hammering.run_trial(scene, setup)
    assert trial.status == "unstable" and trial.depth_m == 0.0


def test_trial_status_paths():
    assert hammering.trial_status(0.004, touched=True, unstable=False) == "ok"
    assert hammering.trial_status(0.0, touched=False, unstable=False) == "miss"
    assert hammering.trial_status(-0.001, touched=True, unstable=False) == "negative"
    assert hammering.trial_status(0.004, touched=True, unstable=True) == "unstable"
    assert hammering.trial_status(float("nan"), touched=True, unstable=False) == "unstable"
    assert set(TRIAL_STATUSES) == {"ok", "miss", "negative", "unstable"}


def test_the_trial_ends_early_once_the_nail_has_stopped(results):
    trial = results["hammer"].trials[0]
    assert trial.simulated_s < trial.contact_time_s + 0.5


def test_mjcf_saves_and_reloads(models, tmp_path):
    scene = hammering.build_scene(models["hammer"])
    xml = scene.xml()
    (tmp_path / "hammer.xml").write_text(xml, encoding="utf-8")
    reloaded = mujoco.MjModel.from_xml_path(str(tmp_path / "hammer.xml"))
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
    mode = binned_mode([d / 1000.0 for d in depths_mm], 1e-3, n_trials)
    assert mode == pytest.approx(expected_mm / 1000.0, abs=1e-12)


@pytest.mark.parametrize("depth_mm, category", [
    (25.0, 4), (10.0, 4), (9.0, 3), (6.0, 3), (5.0, 2), (2.0, 2), (1.0, 1), (0.0, 1),
])
def test_depth_categories(depth_mm, category):
    assert depth_category(depth_mm / 1000.0) == category


def test_results_score_their_trials(results):
    for result in results.values():
        assert result.score == binned_mode(result.outcomes, 1e-3, N_TRIALS)
        assert result.category == depth_category(result.score)
        assert len(result.outcomes) == len(result.statuses) == N_TRIALS


def test_the_built_in_hammer_drives_the_nail_very_well_and_the_pencil_not_at_all(results):
    # issue 16: a realistic claw hammer reaches category 4, a pencil category 1; a pan drives it well too
    assert results["hammer"].category == 4
    assert results["pencil"].category == 1
    assert results["fryingpan"].category >= 3

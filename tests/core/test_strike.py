"""The ideal blow worked out by hand (``strike.ideal_blow``) against the simulated arm and nail, and its physics."""

import subprocess
import sys

import numpy as np
import pytest

from affordance_core import strike
from affordance_core.task import get_task
from tests.conftest import builtin_model, toolweb_model

LANDING = ("hammer", "fryingpan", "spatula", "ladle")
"""The built-ins whose ten simulated blows all land on the nail (the pencil's point misses it)."""


@pytest.fixture(scope="module")
def models():
    return {name: builtin_model(name) for name in (*LANDING, "pencil")}


@pytest.fixture(scope="module")
def trials(models):
    hammering = get_task("hammering")
    return {name: hammering.simulate(models[name], 10, seed=f"strike-{name}").trials for name in LANDING}


@pytest.mark.parametrize("name", LANDING)
def test_the_ideal_swing_reaches_the_simulated_arms_speed(models, trials, name):
    simulated = np.median([t.contact_speed_rad_s for t in trials[name]])
    assert strike.ideal_blow(models[name]).elbow_speed_rad_s == pytest.approx(simulated, rel=0.03)


@pytest.mark.parametrize("name", LANDING)
def test_where_every_blow_lands_the_ideal_depth_is_the_trials(models, trials, name):
    depths = [t.depth_m for t in trials[name]]
    assert all(t.status == "ok" for t in trials[name])
    stop_m = strike.nail_travel_m()
    ideal = strike.ideal_blow(models[name]).depth_m
    assert min(ideal, stop_m) == pytest.approx(np.median(depths), rel=0.2)


def test_the_ideal_depth_orders_the_built_ins_by_what_they_can_drive(models):
    depth = {name: strike.ideal_blow(model).depth_m for name, model in models.items()}
    assert sorted(depth, key=depth.get) == ["pencil", "spatula", "ladle", "hammer", "fryingpan"]
    assert depth["pencil"] < 1e-4  # a pencil's 4 g cannot drive it
    assert depth["fryingpan"] > strike.nail_travel_m()  # the pan would drive it past the box's stop


def test_the_swing_integration_has_converged(models, monkeypatch):
    coarse = strike.ideal_blow(models["hammer"])
    monkeypatch.setattr(strike, "SWING_STEPS", 2000)
    fine = strike.ideal_blow(models["hammer"])
    assert coarse.depth_m == pytest.approx(fine.depth_m, rel=1e-3)
    assert coarse.elbow_speed_rad_s == pytest.approx(fine.elbow_speed_rad_s, rel=1e-3)


def test_the_blows_energy_and_mass_obey_the_mechanics(models):
    for model in models.values():
        blow = strike.ideal_blow(model)
        # the built-ins' levers lighten their blows (speed along the head, turned onto the nail, may not)
        assert 0.0 < blow.effective_mass_kg <= model.mass_kg
        assert blow.energy_j == pytest.approx(0.5 * blow.effective_mass_kg * blow.strike_speed_m_s**2)
    # without damping the wood takes the whole energy through its friction: depth = energy / force
    undamped = strike.SceneParams(nail_damping_n_s_m=0.0)
    blow = strike.ideal_blow(models["hammer"], undamped)
    assert blow.depth_m == pytest.approx(blow.energy_j / undamped.nail_friction_n)
    assert strike.ideal_blow(models["hammer"]).depth_m < blow.depth_m
    # a stronger arm swings faster and drives deeper
    stronger = strike.SceneParams(arm=strike.Arm(peak_torque_n_m=60.0))
    assert strike.ideal_blow(models["hammer"], stronger).depth_m > strike.ideal_blow(models["hammer"]).depth_m


def test_hammering_rows_from_before_the_ideal_blow_or_the_clearance_are_of_an_older_base_version(models, monkeypatch):
    from affordance_core import rows

    keys = {task: rows.base_key(models["spatula"], task) for task in ("hammering", "lifting_pancake")}
    monkeypatch.setattr(rows, "KEYED_FEATURES", {"hammering": ("blow_depth_m",)})
    assert rows.base_key(models["spatula"], "hammering") != keys["hammering"]  # rows from before the clearance
    monkeypatch.setattr(rows, "KEYED_FEATURES", {})
    assert rows.base_key(models["spatula"], "hammering") != keys["hammering"]  # version 0: carried over
    monkeypatch.undo()
    monkeypatch.setitem(rows.KEYED_VERSIONS, "hammering", 1)  # rows whose ideal blow had no friction on the nail head
    assert rows.base_key(models["spatula"], "hammering") != keys["hammering"]
    assert rows.base_key(models["spatula"], "lifting_pancake") == keys["lifting_pancake"]  # its MB+IM reads no blow


def test_the_nail_heads_friction_holds_or_brakes_the_striking_point():
    mass_kg, inertia = 0.3, np.diag([2e-3, 3e-3, 1e-3])  # kg, kg*m^2 about the centre of mass
    lever = np.array([0.12, 0.01, -0.02])  # m: the striking point, well ahead of the centre of mass
    cross = np.array([[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]], [-lever[1], lever[0], 0]])
    per_impulse = np.eye(3) / mass_kg - cross @ np.linalg.solve(inertia, cross)  # the point's dv per impulse
    k = np.cross(lever, [0, 0, 1])
    frictionless = 1.0 / (1.0 / mass_kg + k @ np.linalg.solve(inertia, k))
    for velocity in (np.array([0.0, 0.0, -3.0]), np.array([-1.0, 0.3, -3.0]), np.array([2.5, 0.0, -1.0]),
                     np.array([0.2, -1.5, -2.0])):
        assert strike.strike_mass_kg(mass_kg, inertia, lever, velocity, 0.0) == pytest.approx(frictionless)
        held = strike.strike_impulse_n_s(mass_kg, inertia, lever, velocity, 1e6)  # a head that holds the point
        assert held == pytest.approx(np.linalg.solve(per_impulse, -velocity), rel=1e-6)  # stops all its motion
        impulse = strike.strike_impulse_n_s(mass_kg, inertia, lever, velocity, 0.57)
        after = velocity + per_impulse @ impulse
        assert after[2] == pytest.approx(0.0, abs=1e-9)  # the fall is stopped
        assert np.hypot(*impulse[:2]) <= 0.57 * impulse[2] * (1 + 1e-9)  # within the friction cone
        assert impulse @ (velocity + after) / 2 < 0.0  # the impact takes energy, never gives it
        assert strike.strike_mass_kg(mass_kg, inertia, lever, velocity, 0.57) == pytest.approx(
            impulse[2] / -velocity[2])
    # a point mass (no lever) has its mass at any friction
    assert strike.strike_mass_kg(mass_kg, inertia, np.zeros(3), np.array([1.0, 0.0, -3.0]), 0.57) == \
        pytest.approx(mass_kg)


def test_a_point_that_slides_throughout_the_impact_has_rouths_mass():
    # in the plane of the swing (lever (a, 0, b), turning about Y) a point sliding forward the whole impact
    # gets, per unit of normal impulse, -friction of it forward: dv_z = 1/m + a^2/I + friction * a * b / I
    mass_kg, moment_kg_m2, a_m, b_m = 0.3, 3e-3, 0.12, -0.05
    inertia = np.diag([2e-3, moment_kg_m2, 1e-3])
    lever, velocity = np.array([a_m, 0.0, b_m]), np.array([1.0, 0.0, -3.0])
    per_unit = 1 / mass_kg + a_m**2 / moment_kg_m2 + 0.57 * a_m * b_m / moment_kg_m2
    assert strike.strike_mass_kg(mass_kg, inertia, lever, velocity, 0.57) == pytest.approx(1 / per_unit, rel=1e-9)
    assert strike.strike_mass_kg(mass_kg, inertia, lever, velocity, 0.0) == pytest.approx(
        1 / (1 / mass_kg + a_m**2 / moment_kg_m2), rel=1e-9)


def test_the_impact_integration_has_converged(models, monkeypatch):
    # held at first, then sliding from rest: the steps' count changes the mass by well under 1%
    inertia, lever, velocity = np.diag([2e-3, 3e-3, 1e-3]), np.array([0.1, 0.0, 0.05]), np.array([0.5, 0.0, -1.0])
    coarse = strike.strike_mass_kg(0.3, inertia, lever, velocity, 0.57), strike.ideal_blow(models["hammer"]).depth_m
    monkeypatch.setattr(strike, "IMPACT_STEPS", 20_000)
    fine = strike.strike_mass_kg(0.3, inertia, lever, velocity, 0.57), strike.ideal_blow(models["hammer"]).depth_m
    assert coarse == pytest.approx(fine, rel=1e-3)


def test_scoring_reads_the_ideal_blow_without_importing_a_simulator_or_torch():
    code = ("import sys; from affordance_core.features import feature_row; from affordance_core.scoring import "
            "predict_pairs; print(sorted(m for m in ('mujoco', 'torch', 'open3d') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("drop_m, depth_m", [(0.01, 0.014), (0.04, 0.0)])
def test_a_part_below_the_striking_point_stops_the_blow_where_it_meets_the_box(drop_m, depth_m):
    # a 6 mm ball beside the hammer's face, 3 cm to the side and drop_m lower: the trials stop where it meets
    # the box's top (30 mm below the nail head), or land on the box and miss the nail
    from affordance_core.arm import axis_rotation
    from affordance_core.model import build_tool_model, positioning_transform
    from affordance_core.superquadric import Superquadric
    from affordance_core.tools import BUILTIN_TOOLS

    tool = BUILTIN_TOOLS["hammer"]
    parts = {p.label: p.superquadric for p in tool.parts}
    cloud = tool.cloud(n_points=20_000)
    hammer = build_tool_model(cloud, parts, tool.grasp_label, tool.action_label, mass_kg=tool.mass_kg)
    assert strike.box_clearance_m(hammer) == pytest.approx(strike.nail_travel_m())  # its face meets the nail first
    blow = strike.nominal_blow(hammer)
    beside = blow.strike_from_elbow_m + np.array([0.0, 0.03, -drop_m])  # world axes, from the elbow
    centre = blow.elbow_m + axis_rotation(1, blow.contact_angle_rad).T @ beside  # the positioned tool's frame
    rotation, translation = positioning_transform(parts[tool.grasp_label], parts[tool.action_label], cloud.points)
    centre = rotation.T @ (centre - translation)  # the parts' own frame, which build_tool_model positions
    ball = Superquadric(a1=0.006, a2=0.006, a3=0.006, e1=1.0, e2=1.0, translation=list(centre))
    blocked = build_tool_model(cloud, parts | {4: ball}, tool.grasp_label, tool.action_label, mass_kg=tool.mass_kg)
    clearance = strike.box_clearance_m(blocked)
    assert clearance == pytest.approx(0.03 - drop_m - 0.006, abs=2e-4)
    result = get_task("hammering").simulate(blocked, 10, seed="strike-blocked")
    assert result.score == pytest.approx(depth_m, abs=1.5e-3)  # a mode on whole-millimetre bins
    assert (set(result.statuses) == {"miss"}) == (clearance <= 0.0)
    assert strike.ideal_blow(blocked).depth_m > 0.015  # the ideal blow alone does not see the ball
    assert strike.ideal_score_m(blocked) == pytest.approx(depth_m, abs=1.5e-3)  # its score stops where it meets it


def test_the_hulls_floor_is_the_lowest_point_of_the_convex_hull_on_each_line():
    corners = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (0.5, 2.0)])
    wedge = np.vstack([corners[corners[:, 2] > 1.0], [[-1.0, -1.0, 0.5], [-1.0, 1.0, 0.5]]])  # bottom rises in X
    floors = strike.hull_floor_m(wedge, np.array([[-1.0, 0.0], [0.0, 0.0], [0.5, 0.5], [1.5, 0.0]]))
    np.testing.assert_allclose(floors[:3], [0.5, 1.25, 1.625])  # on the slope from (-1, 0.5) to (1, 2)
    assert floors[3] == np.inf  # a line beside the hull misses it
    assert np.all(strike.hull_floor_m(corners[:4], np.zeros((1, 2))) == np.inf)  # a flat set spans no hull


def test_a_claw_hanging_below_the_face_meets_the_nail_first(toolweb):
    # ToolWeb's hammer_4 swings its claw 3 cm below its face: the trials drive the nail with the claw
    hammer = toolweb_model("hammer_4", 0.9846)
    blow = strike.nominal_blow(hammer)
    contact = strike.first_contact_m(hammer, blow)
    assert contact[2] < blow.strike_from_elbow_m[2] - 0.02
    assert np.hypot(*(contact[:2] - blow.strike_from_elbow_m[:2])) <= strike.SceneParams().nail_head_radius_m + 1e-9
    assert strike.box_clearance_m(hammer) > 0.01  # measured from the claw, which reaches no box before the nail
    hammering = get_task("hammering")
    trials = hammering.simulate(hammer, 10, seed="strike-claw")
    assert hammering.category(strike.ideal_score_m(hammer)) == hammering.category(trials.score) == 4


def test_the_built_ins_meet_the_nail_where_they_are_aimed(models):
    for name in ("hammer", "fryingpan", "spatula", "ladle"):
        blow = strike.nominal_blow(models[name])
        assert np.allclose(strike.first_contact_m(models[name], blow), blow.strike_from_elbow_m, atol=2e-4)

"""The scooping task: open parts from their points, the hold, a compiled world that steps without
warnings, grains held by a mug and not by a pencil, seeded trials, a variant that keeps its mouth."""

import hashlib
import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from affordance_core import alteration, assembly, rows, scoop, scooping, shells
from affordance_core.categories import GRAINS_EDGES, grains_category
from affordance_core.cloud import ToolCloud
from affordance_core.model import joined_action
from affordance_core.superquadric import Superquadric
from affordance_core.task import TASK_MODULES, get_task
from tests.conftest import toolweb_model, worst_grip_turn_deg

SCOOPING = get_task("scooping_grains")
WORLD_V7 = "c594ff56"
"""The first 8 hex digits of the sha256 of ``repr`` of simulator version 7's world: its ``SceneParams()``, box widths
and grain radius (``world_digest``)."""


def sphere_cloud(keep) -> tuple[Superquadric, np.ndarray]:
    sq = Superquadric(a1=0.04, a2=0.04, a3=0.04, e1=1.0, e2=1.0)
    points = sq.sample_surface(4000, seed=1)
    return sq, points[keep(points)]


def test_a_fully_sampled_part_is_closed_and_a_bowl_is_open_facing_its_bare_side():
    sq, everywhere = sphere_cloud(lambda p: np.ones(len(p), bool))
    assert shells.coverage(sq, everywhere).all()
    assert shells.mouth_direction(sq, shells.coverage(sq, everywhere)) is None
    _, bowl = sphere_cloud(lambda p: p[:, 2] < 0.01)  # the upper cap missing: a bowl open to +Z
    covered = shells.coverage(sq, bowl)
    assert shells.is_open(covered)
    mouth = shells.mouth_direction(sq, covered)
    assert mouth[2] > 0.95
    pieces = shells.shell_pieces(sq, covered, 0.003)
    assert len(pieces) == covered.sum() and all(p.shape == (8, 3) for p in pieces)
    # Every piece lies in the wall: between the surface and 3 mm inside it.
    radii = np.linalg.norm(np.vstack(pieces), axis=1)
    assert radii.max() <= 0.04 + 1e-6 and radii.min() >= 0.04 - 0.003 - 1e-6


def test_a_surface_hidden_inside_another_part_is_not_an_opening():
    sq, points = sphere_cloud(lambda p: p[:, 2] < 0.02)
    cap = Superquadric(a1=0.05, a2=0.05, a3=0.03, e1=1.0, e2=1.0, translation=np.array([0.0, 0.0, 0.045]))
    assert shells.is_open(shells.coverage(sq, points))
    assert not shells.is_open(shells.coverage(sq, points, others=[cap]))


def test_a_scans_unseen_underside_is_not_a_mouth_but_a_scanned_bowls_mouth_is(toolweb):
    from affordance_core.io import load_tool
    from affordance_core.mass import tool_mass
    from tests.conftest import benchmark_module

    scans = benchmark_module("scans")
    p = scooping.SceneParams()
    for name, mass_kg, holds in (("bottle_1", 0.1219, False), ("bowl_5", 0.3, True)):
        mesh = scans.scan_copy(load_tool(toolweb / f"{name}_3dwh.ply"), "sl_2v_mesh", name).replace(labels=None)
        assert mesh.normals_from_faces  # each range image's faces face its camera
        model = assembly.tool_pairs(mesh, tool_mass(mesh, mass_kg=mass_kg), max_pairs=1,
                                    task="scooping_grains").first_model
        shapes = shells.tool_shapes(model, p.n_eta, p.n_omega, p.wall_m, model.joined)
        assert (model.action_label in shapes.open_parts) is holds and (shapes.mouth is not None) is holds
        assert (model.action_openings is not None) is holds
        if holds:  # a variant keeps the side the scan saw, and so its mouth
            variant = alteration.apply_vector(model, model.vector)
            assert variant.cloud.normals_from_faces and variant.action_openings is not None
            assert model.action_label in shells.tool_shapes(variant, p.n_eta, p.n_omega, p.wall_m,
                                                            variant.joined).open_parts
            continue
        # Two views from above never saw the bottle's underside: bare cells, every point facing out. Taken as
        # normals that may face either way, the bare side is a mouth again, and the key tells the two apart.
        either_way = replace(model, cloud=model.cloud.replace(normals_from_faces=False))
        assert model.action_label in shells.tool_shapes(either_way, p.n_eta, p.n_omega, p.wall_m,
                                                        either_way.joined).open_parts
        assert rows.base_key(model, SCOOPING.name) != rows.base_key(either_way, SCOOPING.name)


def test_a_part_with_face_normals_is_open_only_where_it_shows_its_inside():
    sq, points = sphere_cloud(lambda p: p[:, 2] < 0.01)  # a ball's lower part, seen from outside only
    covered = shells.coverage(sq, points)
    inside = np.vstack([points, 0.9 * points[points[:, 2] < -0.01]])  # and a bowl's inner wall within it
    facing = np.vstack([sq.surface_normals(points), -sq.surface_normals(points[points[:, 2] < -0.01])])

    def share(pts, normals, from_faces=True):
        cloud = ToolCloud(points=pts, normals=normals, labels=np.zeros(len(pts), int), normals_from_faces=from_faces)
        return shells.inner_wall_share(sq, cloud, (0,))

    assert share(points, sq.surface_normals(points)) == 0.0
    assert not shells.is_open(covered, share(points, sq.surface_normals(points)))
    assert share(inside, facing) > shells.INNER_WALL_SHARE and shells.is_open(covered, share(inside, facing))
    assert share(points, sq.surface_normals(points), from_faces=False) is None and shells.is_open(covered, None)


def test_the_hold_turns_the_mouth_up_with_the_forearm_level():
    for mouth in ([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.7, 0.0, -0.7]):
        mouth = np.asarray(mouth) / np.linalg.norm(mouth)
        hold = scooping.hold_rotation(mouth)
        np.testing.assert_allclose(hold @ mouth, [0.0, 0.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(hold @ hold.T, np.eye(3), atol=1e-12)
    # A closed tool lies along the forearm (+Z to +X), its -X side up.
    hold = scooping.hold_rotation(None)
    np.testing.assert_allclose(hold @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(hold @ [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], atol=1e-12)


def test_the_forearm_goes_down_a_quarter_turn_waits_and_comes_back():
    p = scooping.SceneParams()
    down = p.settle_s + p.swing_arc_rad / p.swing_speed_rad_s
    assert scooping.pose_rad(0.0) == (0.0, 0.0)
    assert scooping.pose_rad(down + 0.5 * p.wait_s) == pytest.approx((0.5 * math.pi, 0.0))
    assert scooping.pose_rad(down + p.wait_s + 1.0) == pytest.approx((0.5 * math.pi - 1.0, 0.0))
    assert scooping.pose_rad(scooping.trial_duration_s()) == (0.0, 0.0)


def test_a_levelling_wrist_turns_the_tool_up_as_the_forearm_rises_then_keeps_it_level():
    p = scooping.SceneParams(wrist_scoop=True, level_in_grains=False)
    rise = p.settle_s + p.swing_arc_rad / p.swing_speed_rad_s + p.wait_s
    assert scooping.trial_duration_s(p) == scooping.trial_duration_s()
    assert scooping.pose_rad(rise - 0.1, p) == pytest.approx((0.5 * math.pi, 0.0))  # the way down is the world's
    forearm, wrist = scooping.pose_rad(rise + 0.3, p)
    assert forearm == pytest.approx(0.5 * math.pi - 0.3) and wrist == pytest.approx(-0.3)  # turning up
    for t in np.linspace(rise + 0.25 * math.pi + 1e-6, scooping.trial_duration_s(p), 7):
        forearm, wrist = scooping.pose_rad(float(t), p)
        assert forearm + wrist == pytest.approx(0.0)  # level from halfway up


@pytest.fixture(scope="module")
def mug(toolweb):
    return toolweb_model("mug_1", 0.36, "scooping_grains")


@pytest.fixture(scope="module")
def pencil():
    tool = assembly.load("pencil")
    return assembly.tool_pairs(tool, assembly.resolve_mass(tool)).first_model


def test_the_world_compiles_and_steps_without_warnings(mug):
    scene = SCOOPING.build_scene(mug)
    assert scene.open_parts  # the mug's body has a mouth
    assert len(scene.grain_bodies) <= scene.params.max_grains
    # The box is filled below the tool: every grain starts under the lowest point the raised tool holds.
    assert scene.grain_lattice_m[:, 2].max() < scene.elbow_m[2]
    data = mujoco.MjData(scene.model)
    mujoco.mj_step(scene.model, data, nstep=50)
    assert not data.warning.number.any() and np.isfinite(data.qpos).all()


def test_the_box_lies_under_the_bottom_of_the_swing_even_when_cut(mug):
    pan = assembly.load("fryingpan")
    # At most 150 grains, the pan's 16-grain sweep (in a box 5 grains wide, 3 deep) is cut to 10.
    cut = scooping.SceneParams(max_grains=150, box_width_grains=5)
    for model, params in ((mug, scooping.SceneParams()),
                          (assembly.tool_pairs(pan, assembly.resolve_mass(pan)).first_model, cut)):
        scene = SCOOPING.build_scene(model, params)
        hold = scooping.hold_rotation(scene.mouth)
        held = scoop._held(scene.action_vertices_m, scene.grip_m, hold, scene.params.arm)
        bottom = scene.elbow_m + held @ scooping.forearm_rotation(0.5 * math.pi).T  # the forearm hanging
        grains_x = scene.grain_lattice_m[:, 0]
        assert grains_x.min() - scene.params.grain_radius_m <= bottom[:, 0].min()
        assert bottom[:, 0].max() <= grains_x.max() + scene.params.grain_radius_m
    assert len(scene.grain_bodies) == cut.max_grains  # the pan's long sweep cut the box


def test_a_mug_scoops_grains_a_pencil_none_and_trials_repeat(mug, pencil):
    held = SCOOPING.simulate(mug, 1, seed="test")
    assert held.statuses == ("ok",) and held.score >= 2  # 4-8 under five OpenBLAS kernels (chaotic)
    nothing = SCOOPING.simulate(pencil, 1, seed="test")
    assert nothing.statuses == ("ok",) and nothing.score == 0.0 and nothing.category == 1
    again = SCOOPING.simulate(pencil, 1, seed="test")
    assert again.outcomes == nothing.outcomes
    assert held.to_dict().keys() == {"mode_grains", "category", "trials_grains", "trial_status"}


def test_a_variant_keeps_its_bases_mouth_and_still_scoops(mug, pencil):
    # A variant's action part is resampled from its new superquadric; sampled all over, the mug's own vector
    # realised had no mouth and held no grain.
    openings = mug.action_openings
    assert openings is not None and pencil.action_openings is None
    for factor in (1.0, 0.7, 1.3):
        vector = np.array(mug.vector)
        vector[:3] *= factor
        np.testing.assert_array_equal(alteration.apply_vector(mug, vector).action_openings, openings)
    held = SCOOPING.simulate(alteration.apply_vector(mug, mug.vector), 1, seed="test")
    assert held.statuses == ("ok",) and held.score >= 5


def test_a_variant_of_a_bowl_cut_in_two_is_a_bowl_again(toolweb):
    """A bowl's half varied keeps its own cells: the other half neither hides nor covers it, so the scene joins
    the two again and the bowl, its own vector realised or its action half a tenth larger, is open and scoops.
    Before, the other half's superquadric hid the new half's samples and such variants held nothing."""
    bowl = toolweb_model("bowl_5", 0.2694, "scooping_grains")
    assert bowl.joined[1][1:] == (bowl.grasp_label,)
    p = scooping.SceneParams()
    for factor in (1.0, 1.1):
        vector = np.array(bowl.vector)
        vector[:3] *= factor
        variant = alteration.apply_vector(bowl, vector)
        assert variant.join == bowl.joined[1] == variant.joined[1]  # carried, though the fit explains under 98%
        shapes = shells.tool_shapes(variant, p.n_eta, p.n_omega, p.wall_m, variant.joined)
        assert shapes.open_parts == (bowl.action_label,) and shapes.pieces[bowl.grasp_label] == []
    held = SCOOPING.simulate(variant, 1, seed="test")
    assert held.statuses == ("ok",) and held.score >= 1  # 2 (version 5's world: 5 or more; before, none)


def test_a_joined_bases_key_names_how_its_variants_are_realised(toolweb, pencil, monkeypatch):
    bowl = toolweb_model("bowl_5", 0.2694, "scooping_grains")
    keys = rows.base_key(bowl), rows.base_key(pencil)
    monkeypatch.setattr(rows, "JOINED_REALISATION", "0")
    assert rows.base_key(bowl) != keys[0] and rows.base_key(pencil) == keys[1]


def test_an_open_bases_key_names_how_its_variants_are_realised(mug, pencil, monkeypatch):
    keys = rows.base_key(mug), rows.base_key(pencil)
    monkeypatch.setattr(rows, "OPEN_REALISATION", "1")
    assert rows.base_key(mug) != keys[0]  # rows of the mug realised the old way are recomputed
    assert rows.base_key(pencil) == keys[1]  # a closed part's rows stand


def test_categories_follow_the_stated_edges():
    low, mid, high = GRAINS_EDGES
    assert [grains_category(g) for g in (0, low + 0.5, mid + 0.5, high + 0.5)] == [1, 2, 3, 4]


def test_every_task_is_named_and_an_unknown_one_is_refused():
    assert list(TASK_MODULES) == ["hammering", "lifting_pancake", "scooping_grains"]
    assert {get_task(name).name for name in TASK_MODULES} == set(TASK_MODULES)
    with pytest.raises(ValueError, match="unknown task 'cutting'.*hammering, lifting_pancake, scooping_grains"):
        get_task("cutting")


def test_a_spoon_held_in_the_hand_does_not_turn_in_the_grip_as_it_scoops(toolweb):
    """MuJoCo's weld pulls with an acceleration: welded alone, a 52 g spoon turned 47 degrees in the grip as the
    grains pushed it. Carried by the hand it turns by a few degrees (the 20 ms weld lags the forearm and the
    levelling wrist: 6.7, and under 6 in version 5's world, which does not level it)."""
    spoon = toolweb_model("spoon_2", 0.0518, "scooping_grains")
    held = scooping.SceneParams()
    assert held.hand_held and worst_grip_turn_deg(scooping, spoon, held, "spoon") < 8.0
    assert worst_grip_turn_deg(scooping, spoon, scooping.SceneParams(hand_held=False), "spoon") > 20.0


def test_a_mug_scooped_with_a_levelling_wrist_holds_grains(mug):
    held = SCOOPING.simulate(mug, 1, seed="test", params=scooping.SceneParams(wrist_scoop=True, level_in_grains=False))
    assert held.statuses == ("ok",) and held.score >= 3


def test_a_wrist_levelling_in_the_grains_turns_the_mouth_up_on_the_way_up_then_keeps_it_level():
    p = scooping.SceneParams()
    rise = p.settle_s + p.swing_arc_rad / p.swing_speed_rad_s + p.wait_s
    assert scooping.trial_duration_s(p) == scooping.trial_duration_s()
    assert scooping.pose_rad(rise + 0.3, p) == scooping.pose_rad(rise + 0.3)  # the forearm is the world's
    assert scooping.level_rad(rise - 0.1, 2.0, p) == 0.0
    assert scooping.level_rad(rise + 0.3, 2.0, p) == pytest.approx(-0.6)  # turning up at 2 rad/s
    for t in np.linspace(rise + math.pi / 6 + 1e-6, scooping.trial_duration_s(p), 7):
        assert scooping.level_rad(float(t), 2.0, p) == pytest.approx(-scooping.pose_rad(float(t), p)[0])  # level
    for t in np.linspace(0.0, scooping.trial_duration_s(), 50):
        assert scooping.level_rad(float(t), None) == 0.0  # nothing levelled, no turn
    with pytest.raises(ValueError, match="choose one"):
        scooping.SceneParams(wrist_scoop=True, level_in_grains=True)


def test_the_levelling_wrist_turns_the_tool_about_its_action_parts_middle(mug):
    scene = SCOOPING.build_scene(mug)
    hold, arm = scooping.hold_rotation(scene.mouth), scene.params.arm
    points = np.vstack([scene.action_vertices_m, scene.action_middle_m])
    swung = scoop._held(points, scene.grip_m, hold, arm, (1.0, 0.0))
    assert np.array_equal(scoop._held(points, scene.grip_m, hold, arm, (1.0, 0.0, 0.0), scene.action_middle_m),
                          swung)  # no turn, the points bit for bit
    turned = scoop._held(points, scene.grip_m, hold, arm, (1.0, 0.0, -1.0), scene.action_middle_m)
    np.testing.assert_allclose(turned[-1], swung[-1], atol=1e-12)  # the middle stays where it is
    # Turned back by the forearm's angle, the tool lies as it does with the forearm level, shifted.
    level = scoop._held(points, scene.grip_m, hold, arm, (0.0, 0.0))
    np.testing.assert_allclose(turned - turned[-1], level - level[-1], atol=1e-12)


def test_the_simulated_tool_follows_the_levelling_pose(mug):
    """``run_trial`` places the hand where ``_held`` (which sizes the box and the elbow's height) says it is."""
    scene = SCOOPING.build_scene(mug, scooping.SceneParams(level_in_grains=True))
    p = scene.params
    assert p.level_in_grains and 0.0 < scene.level_speed_rad_s <= p.level_speed_max_rad_s
    setup = replace(scooping.trial_setup("test", 0, p), elbow_shift_m=(0.0, 0.0), roll_error_rad=0.0)
    hold, worst = scooping.hold_rotation(scene.mouth), [0.0]
    turned_at = []

    def watch(_, data):
        t = float(data.time)
        level = scooping.level_rad(t, scene.level_speed_rad_s, p)
        if level == 0.0:
            return
        turned_at.append(t)
        expected = scene.elbow_m + scoop._held(scene.action_vertices_m, scene.grip_m, hold, p.arm,
                                                  (*scooping.pose_rad(t, p), level), scene.action_middle_m)
        placed = data.mocap_pos[0] + scene.action_vertices_m @ rotation(data.mocap_quat[0]).T
        worst[0] = max(worst[0], float(np.abs(placed - expected).max()))

    scooping.run_trial(scene, setup, watch)
    assert turned_at and worst[0] < 1e-9


def world_digest() -> str:
    return hashlib.sha256(repr((scooping.SceneParams(), scoop.BOX_WIDTHS_GRAINS, scoop.GRAIN_RADIUS_M)).encode()
                          ).hexdigest()[:8]


def test_the_shipped_world_is_that_of_simulator_version_7(mug):
    """A change to the world's constants or to where it holds a tool and puts the box must bump
    ``scooping.SIM_VERSION`` (datasets' rows key on it), so both are pinned, the layout to 10 um. The trials
    cannot be: grains are chaotic, and one machine's rounding apart from another's (numpy's BLAS kernel alone
    moves the mug's model in its last bits) moves a mug's count, so its two trials are held only near what those
    roundings gave (25-28 grains under four OpenBLAS kernels; in version 6's box, 3 grains deep, 2-8)."""
    assert (scooping.SIM_VERSION, world_digest()) == ("7", WORLD_V7)
    where = scoop.layout(mug)
    assert where.elbow_m == pytest.approx([0.0, 0.0, 0.45955], abs=1e-5) and tuple(where.box_counts) == (14, 7)
    assert where.box_centre_m == pytest.approx([0.12357, 0.04177], abs=1e-5)
    assert (where.level_speed_rad_s, where.fill_m) == pytest.approx((0.6981, 0.145), abs=1e-4)
    held = SCOOPING.simulate(mug, 2, seed="test")
    assert held.statuses == ("ok", "ok") and all(18.0 <= n <= 36.0 for n in held.outcomes)


def test_a_closed_tool_is_not_levelled_and_a_mug_levelled_in_the_grains_holds_them(mug, pencil):
    levelled = scooping.SceneParams()
    assert levelled.level_in_grains
    closed = SCOOPING.build_scene(pencil, levelled)
    assert closed.level_speed_rad_s is None
    assert all(len(pose) == 2 for pose in scoop._poses(closed.params, closed.level_speed_rad_s))  # version 5's
    swung = SCOOPING.build_scene(pencil, scooping.SceneParams(level_in_grains=False))
    assert np.array_equal(closed.elbow_m, swung.elbow_m)
    assert np.array_equal(closed.grain_lattice_m, swung.grain_lattice_m)
    held = SCOOPING.simulate(mug, 1, seed="test", params=levelled)
    assert held.statuses == ("ok",) and held.score >= 3  # 5 (the world's swing: 16)


def rotation(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


def deepest_action_m(scene) -> float:
    """The lowest the action part reaches over the swing (m above the box's floor), the elbow where it is built."""
    p = scene.params
    hold = scooping.hold_rotation(scene.mouth)
    swept = [scoop._held(scene.action_vertices_m, scene.grip_m, hold, p.arm, pose, scene.action_middle_m)
             for pose in scoop._poses(p, scene.level_speed_rad_s)]
    return scene.elbow_m[2] + min(float(s[:, 2].min()) for s in swept)


def test_a_pan_wider_than_the_box_rests_on_its_side_walls(toolweb):
    """A 26 cm frying pan over the shipped box, 7 grains (21 cm) wide, stays above the walls, its face at the
    grains' top; version 3's box, as wide as the pan, let it dip to the floor and hold some 20 grains."""
    pan = toolweb_model("fyingpan_1", 0.9676, "scooping_grains")
    shipped = scooping.SceneParams()
    assert shipped.box_width_grains == 7
    scene = SCOOPING.build_scene(pan)
    top_m = shipped.layers * 2 * shipped.grain_radius_m
    assert deepest_action_m(scene) > top_m - shipped.grain_radius_m
    assert np.ptp(scene.grain_lattice_m[:, 1]) < 7 * 2.04 * shipped.grain_radius_m
    as_wide = SCOOPING.build_scene(pan, scooping.SceneParams(box_width_grains=None))
    assert deepest_action_m(as_wide) == pytest.approx(shipped.clearance_m)


def test_a_bowl_is_dipped_where_it_fits_between_the_walls(mug, toolweb):
    """ToolWeb's bowl_6, 18 cm across, reaches the floor's clearance in the shipped box, 7 grains (21 cm) wide, as
    the mug does; a box 5 grains (15 cm) wide holds it up on its walls."""
    bowl = toolweb_model("bowl_6", 0.2449, "scooping_grains")
    assert deepest_action_m(SCOOPING.build_scene(bowl, scooping.SceneParams(box_width_grains=5))) > 0.05
    scene = SCOOPING.build_scene(bowl)
    assert deepest_action_m(scene) == pytest.approx(scene.params.clearance_m)
    assert deepest_action_m(SCOOPING.build_scene(mug)) == pytest.approx(scene.params.clearance_m)


def test_the_box_moves_across_to_where_the_tool_fits_between_its_walls():
    """A tool 20 cm across, from y = -8 to 12 cm, over a box 21 cm wide built round y = 0: centred, its edge
    would lie beside the box, over a wall; moved 1.5-2.5 cm across, nothing is beside it."""
    y = np.linspace(-0.08, 0.12, 21)
    tool = np.column_stack([np.zeros_like(y), y, np.full_like(y, 0.02)])[None]  # one pose, every point low
    size = np.array([0.3, 0.21])
    centre_y, above = scoop._across_side_walls(tool, np.zeros(2), size, wall_height_m=0.15)
    assert 0.015 < centre_y < 0.025 and above == -np.inf
    _, narrow_above = scoop._across_side_walls(tool, np.zeros(2), np.array([0.3, 0.15]), 0.15)
    assert narrow_above == pytest.approx(0.13)


def test_a_bowl_cut_in_halves_is_one_open_bowl_and_scoops(toolweb):
    """ToolWeb cuts each bowl into two halves, and each half's superquadric is fitted out to a whole, closed bowl
    that covered the other's mouth: every bowl held 0-1 grains. Joined, the halves make one open bowl, its mouth
    up as held, and in the shipped box (7 grains, 21 cm wide) it holds several grains in every trial (5-9 under
    three OpenBLAS kernels)."""
    bowl = toolweb_model("bowl_5", 0.2694, "scooping_grains")
    surface, labels = joined_action(bowl)
    assert labels[0] == bowl.action_label and sorted(labels) == sorted(bowl.parts)
    p = scooping.SceneParams()
    shapes = shells.tool_shapes(bowl, p.n_eta, p.n_omega, p.wall_m, (surface, labels))
    assert shapes.open_parts == (bowl.action_label,) and shapes.pieces[bowl.grasp_label] == []
    assert (scooping.hold_rotation(shapes.mouth) @ shapes.mouth)[2] == pytest.approx(1.0)
    held = SCOOPING.simulate(bowl, 3, seed="test")
    assert held.statuses == ("ok",) * 3 and min(held.outcomes) >= 3.0 and np.median(held.outcomes) >= 5.0


def test_a_mugs_handle_a_hammers_head_and_a_spoons_handle_are_not_joined_to_the_action_part(mug, toolweb):
    spoon = toolweb_model("spoon_2", 0.0518, "scooping_grains")
    hammer = toolweb_model("hammer_1", 0.6, "scooping_grains")
    for model in (mug, spoon, hammer):
        surface, labels = joined_action(model)
        assert labels == (model.action_label,) and surface is model.parts[model.action_label]


def test_an_action_part_mostly_inside_another_is_not_rebuilt_on_its_surface(toolweb):
    """A part that keeps a tenth of its points (a variant's shrunken head, say) is never joined to its neighbour,
    whose superquadric explains them all: the action part would be built on the neighbour's surface. A variant
    that carries its base's join is held to the same share."""
    bowl = toolweb_model("bowl_5", 0.2694, "scooping_grains")
    labels = bowl.cloud.labels.copy()
    own = np.flatnonzero(labels == bowl.action_label)
    labels[own[len(own) // 10:]] = bowl.grasp_label
    shrunk = replace(bowl, cloud=bowl.cloud.replace(labels=labels))
    surface, joined = joined_action(shrunk)
    assert joined == (bowl.action_label,) and surface is shrunk.parts[bowl.action_label]
    # nor when it is a variant that carries its base's join
    carried = replace(shrunk, join=bowl.joined[1])
    assert carried.joined == (shrunk.parts[bowl.action_label], (bowl.action_label,))


def test_the_built_in_ladle_is_held_with_its_open_bowl_up():
    """The ladle's bowl, open towards +X, is a wall over its covered cells, held mouth up as the forearm is level."""
    ladle = assembly.base_model("ladle", task="scooping_grains")
    p = scooping.SceneParams()
    shapes = shells.tool_shapes(ladle, p.n_eta, p.n_omega, p.wall_m)
    assert shapes.open_parts == (ladle.action_label,) and shapes.mouth[0] > 0.99
    assert (scooping.hold_rotation(shapes.mouth) @ shapes.mouth)[2] == pytest.approx(1.0)


def test_the_calibration_simulates_the_shipped_world_alone():
    """Version 6 calibrates the category edges only (version 5 also chose the box's side: 7 of the world's 5 x 7)."""
    assert scooping.WORLD_CHOICES == {"box 7 grains wide": scooping.SceneParams()}
    with pytest.raises(ValueError, match="outcome choices and world choices"):
        replace(get_task("lifting_pancake"), world_choices=scooping.WORLD_CHOICES)

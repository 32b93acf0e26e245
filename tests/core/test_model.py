import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affordance_core import shells
from affordance_core.errors import ToolInputError
from affordance_core.model import VECTOR_NAMES, build_tool_model, composite_mass_properties, x_offset_m
from affordance_core.tools import BUILTIN_TOOLS

MOTION = (Rotation.from_euler("xyz", [0.4, 1.2, -2.0]).as_matrix(), np.array([0.3, -0.1, 0.5]))


def built_in_model(name, motion=None, **mass):
    tool = BUILTIN_TOOLS[name]
    cloud = tool.cloud(n_points=20_000)
    parts = {p.label: p.superquadric for p in tool.parts}
    if motion is not None:
        rotation, translation = motion
        cloud = cloud.replace(points=cloud.points @ rotation.T + translation, normals=cloud.normals @ rotation.T)
        parts = {label: sq.transformed(rotation, translation) for label, sq in parts.items()}
    return build_tool_model(cloud, parts, tool.grasp_label, tool.action_label, **(mass or {"mass_kg": tool.mass_kg}))


@pytest.mark.parametrize("name", list(BUILTIN_TOOLS))
def test_positioning_puts_the_grasp_on_z_the_action_on_top_and_the_base_at_the_origin(name):
    model = built_in_model(name, MOTION)
    grasp, action = model.parts[model.grasp_label], model.parts[model.action_label]
    axis = grasp.rotation[:, int(np.argmax(grasp.scale))]
    assert abs(abs(axis[2]) - 1.0) < 1e-9
    np.testing.assert_allclose(grasp.centroid[:2], 0.0, atol=1e-9)
    assert model.cloud.points[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert action.centroid[2] > grasp.centroid[2]
    # the action side faces +X: its points reach past the grasp axis there, or (the ladle's bowl) its open side
    if model.action_openings is None:
        assert model.cloud.points[model.cloud.labels == model.action_label][:, 0].max() > 0
    else:
        assert shells.mouth_direction(action, model.action_openings)[0] > 0.99


@pytest.mark.parametrize("name", ["hammer", "fryingpan", "ladle"])
def test_positioned_tool_does_not_depend_on_its_starting_pose(name):
    still, moved = built_in_model(name), built_in_model(name, MOTION)
    np.testing.assert_allclose(moved.vector, still.vector, atol=1e-9)
    np.testing.assert_allclose(moved.cloud.points, still.cloud.points, atol=1e-9)
    np.testing.assert_allclose(moved.principal_inertia_kg_m2, still.principal_inertia_kg_m2, rtol=1e-9)


def test_hammer_vector_reads_off_the_head():
    model = built_in_model("hammer", MOTION)
    head = BUILTIN_TOOLS["hammer"].part(2).superquadric
    v = model.named_vector
    assert list(v) == list(VECTOR_NAMES)
    assert (v["a1"], v["a2"], v["a3"], v["e1"], v["e2"], v["kx"], v["ky"]) == pytest.approx(
        (head.a1, head.a2, head.a3, head.e1, head.e2, head.kx, head.ky))
    assert v["angle_z"] == pytest.approx(np.pi / 2)  # head across the handle
    handle_centre = BUILTIN_TOOLS["hammer"].part(1).superquadric.centroid
    assert v["dist_centers"] == pytest.approx(np.linalg.norm(head.centroid - handle_centre), rel=1e-9)
    assert 0.0 < v["angle_centers"] < 0.2


def test_frying_pan_strikes_with_its_face():
    model = built_in_model("fryingpan", MOTION)
    pan = model.parts[model.action_label]
    face_normal = pan.rotation[:, int(np.argmin(pan.scale))]
    assert abs(face_normal[0]) == pytest.approx(1.0, abs=1e-9)


def test_mass_from_measured_mass_or_density():
    by_mass = built_in_model("hammer", mass_kg=0.6)
    assert by_mass.mass_kg == pytest.approx(0.6)
    by_density = built_in_model("hammer", density_kg_m3=by_mass.density_kg_m3)
    assert by_density.mass_kg == pytest.approx(0.6)
    np.testing.assert_allclose(by_density.inertia_kg_m2, by_mass.inertia_kg_m2, rtol=1e-12)


def test_composite_inertia_matches_monte_carlo_of_the_built_in_mesh():
    tool = BUILTIN_TOOLS["hammer"]
    parts = {p.label: p.superquadric for p in tool.parts}
    density = 1000.0
    mass, com, inertia = composite_mass_properties(parts, density)
    lo = np.min([sq.mesh(16, 32)[0].min(axis=0) for sq in parts.values()], axis=0) - 1e-3
    hi = np.max([sq.mesh(16, 32)[0].max(axis=0) for sq in parts.values()], axis=0) + 1e-3
    rng = np.random.default_rng(0)
    points = lo + (hi - lo) * rng.random((3_000_000, 3))
    # weight = how many parts hold the point: the composite counts overlaps once per part
    weight = np.sum([sq.contains(points) for sq in parts.values()], axis=0).astype(float)
    cell_mass = density * np.prod(hi - lo) / len(points)
    mc_mass = cell_mass * weight.sum()
    mc_com = (weight[:, None] * points).sum(axis=0) / weight.sum()
    d = points - mc_com
    mc_inertia = cell_mass * (np.eye(3) * np.sum(weight * np.einsum("ij,ij->i", d, d)) - (weight[:, None] * d).T @ d)
    assert mass == pytest.approx(mc_mass, rel=0.01)
    np.testing.assert_allclose(com, mc_com, atol=1e-3)
    np.testing.assert_allclose(np.linalg.eigvalsh(inertia), np.linalg.eigvalsh(mc_inertia), rtol=0.02)


def test_x_offset_places_the_strike_at_the_nail():
    model = built_in_model("hammer")
    offset = x_offset_m(model, target_distance_m=0.325, target_height_m=0.05)
    strike = model.cloud.points[model.cloud.labels == 2][:, 0].max()
    radius = np.hypot(strike, model.parts[2].centroid[2])
    assert offset + np.sqrt(radius**2 - 0.05**2) == pytest.approx(0.325)


def test_bad_model_requests():
    tool = BUILTIN_TOOLS["hammer"]
    cloud = tool.cloud(n_points=2000)
    parts = {p.label: p.superquadric for p in tool.parts}
    with pytest.raises(ToolInputError, match="has no fitted part 9"):
        build_tool_model(cloud, parts, 1, 9, mass_kg=1.0)
    with pytest.raises(ToolInputError, match="must differ"):
        build_tool_model(cloud, parts, 1, 1, mass_kg=1.0)
    with pytest.raises(ToolInputError, match="either a density"):
        build_tool_model(cloud, parts, 1, 2)
    with pytest.raises(ToolInputError, match="mass must be positive"):
        build_tool_model(cloud, parts, 1, 2, mass_kg=0.0)


def test_x_offset_of_a_buried_action_part_uses_its_surface():
    import dataclasses

    model = built_in_model("hammer")
    buried = dataclasses.replace(model, cloud=model.cloud.select(model.cloud.labels != model.action_label))
    offset = x_offset_m(buried)
    strike = model.parts[2].mesh(16, 32)[0][:, 0].max()
    radius = np.hypot(strike, model.parts[2].centroid[2])
    assert offset + np.sqrt(radius**2 - 0.05**2) == pytest.approx(0.325)

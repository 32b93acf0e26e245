import numpy as np
import pytest
from scipy.spatial import cKDTree

from affordance_core.errors import ToolInputError
from affordance_core.io import load_tool, save_ply
from affordance_core.materials import DENSITY_KG_M3, density_kg_m3
from affordance_core.tools import BUILTIN_TOOLS, builtin_tool, resolve_tool


def test_the_three_built_ins_exist():
    assert {"hammer", "pencil", "fryingpan"} <= set(BUILTIN_TOOLS)


@pytest.mark.parametrize("name, length_m, mass_kg", [
    ("hammer", (0.28, 0.36), (0.5, 0.9)),     # 16 oz claw hammer
    ("pencil", (0.17, 0.19), (0.003, 0.008)),
    ("fryingpan", (0.38, 0.50), (0.8, 2.0)),
    ("ladle", (0.28, 0.36), (0.1, 0.3)),      # soup ladle, bowl 9 cm
])
def test_built_ins_are_sized_like_the_real_objects(name, length_m, mass_kg):
    tool = BUILTIN_TOOLS[name]
    cloud = tool.cloud(n_points=5000)
    assert length_m[0] <= cloud.extent_m.max() <= length_m[1]
    assert mass_kg[0] <= tool.mass_kg <= mass_kg[1]


@pytest.mark.parametrize("name", list(BUILTIN_TOOLS))
def test_built_in_cloud_is_labelled_and_on_the_outer_surface(name):
    tool = BUILTIN_TOOLS[name]
    cloud = tool.cloud(n_points=8000, seed=3)
    assert len(cloud) == 8000
    assert cloud.part_labels.tolist() == sorted(p.label for p in tool.parts)
    assert {tool.grasp_label, tool.action_label} <= set(cloud.part_labels.tolist())
    for part in tool.parts:
        own = cloud.part(part.label).points
        np.testing.assert_allclose(part.superquadric.inside_outside(own), 1.0, atol=1e-6)
        for other in tool.parts:
            if other is not part:
                assert not other.superquadric.contains(own).any()  # no buried samples


@pytest.mark.parametrize("name", list(BUILTIN_TOOLS))
def test_built_in_parts_touch(name):
    # the parts form one connected object: every part has a neighbour within 2 mm
    cloud = BUILTIN_TOOLS[name].cloud(n_points=20_000)
    for label in cloud.part_labels:
        mine = cloud.part(label).points
        others = cloud.points[cloud.labels != label]
        assert cKDTree(others).query(mine)[0].min() < 0.002


def test_the_ladle_s_bowl_has_no_points_on_its_open_front_half():
    ladle = BUILTIN_TOOLS["ladle"]
    assert ladle.part(ladle.action_label).open_above_m == 0.0
    points = ladle.cloud(n_points=8000).part(ladle.action_label).points
    assert points[:, 0].max() <= 1e-9 < -points[:, 0].min()  # the bowl's centre at x = 0, its mouth towards +X


def test_built_in_cloud_is_deterministic():
    a = BUILTIN_TOOLS["hammer"].cloud(n_points=3000, seed=7)
    b = BUILTIN_TOOLS["hammer"].cloud(n_points=3000, seed=7)
    np.testing.assert_array_equal(a.points, b.points)


def test_the_hammer_head_is_the_heavy_part():
    tool = BUILTIN_TOOLS["hammer"]
    assert tool.part(tool.action_label).mass_kg > 0.5 * tool.mass_kg


def test_measured_mass_overrides_materials():
    pan = BUILTIN_TOOLS["fryingpan"]
    assert pan.measured_mass_kg == pan.mass_kg
    assert pan.material_mass_kg > pan.mass_kg  # the solid body over-counts the thin pan


def test_export_round_trip(tmp_path):
    cloud = BUILTIN_TOOLS["pencil"].cloud(n_points=4000)
    loaded = load_tool(save_ply(cloud, tmp_path / "pencil.ply"))
    np.testing.assert_array_equal(loaded.labels, cloud.labels)
    np.testing.assert_allclose(loaded.points, cloud.points)


def test_resolve_tool_by_name_or_path(tmp_path, toolweb):
    assert resolve_tool("Hammer", n_points=1000).name == "hammer"
    assert resolve_tool(str(toolweb / "mallet_1_3dwh.ply")).name == "mallet_1_3dwh"
    with pytest.raises(ToolInputError, match="no such file"):
        resolve_tool("spanner")
    with pytest.raises(ToolInputError, match="no built-in tool of that name"):
        builtin_tool("spanner")


def test_materials():
    assert density_kg_m3("Stainless steel") == 7900.0
    assert density_kg_m3("aluminum") == DENSITY_KG_M3["aluminium"]
    with pytest.raises(ToolInputError, match="unknown material 'unobtainium'"):
        density_kg_m3("unobtainium")

import warnings

import numpy as np
import pytest

from affordance_core import intake, preprocess
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.io import load_tool
from affordance_core.tools import BUILTIN_TOOLS


@pytest.fixture(scope="module")
def hammer():
    return BUILTIN_TOOLS["hammer"].cloud(n_points=20_000)


@pytest.mark.parametrize("units", [1.0, 1e-3, 1e-2, 1e-4])
def test_thesis_rescale_recovers_metres_from_unknown_units(hammer, units):
    # the same hammer written in mm, cm, or 0.1 mm comes back at ~30 cm
    scaled = hammer.replace(points=hammer.points / units)
    out = preprocess.rescale_thesis(scaled)
    longest = preprocess.longest_dimension_m(out)
    assert preprocess.THESIS_MIN_LONGEST_M <= longest <= preprocess.THESIS_MAX_LONGEST_M
    assert longest == pytest.approx(preprocess.longest_dimension_m(hammer), rel=1e-9)


def test_rescale_to_longest_and_centre(hammer):
    out = preprocess.center(preprocess.rescale_to_longest(hammer, 0.5))
    assert preprocess.longest_dimension_m(out) == pytest.approx(0.5)
    np.testing.assert_allclose(out.points.mean(axis=0), 0.0, atol=1e-12)
    with pytest.raises(ToolInputError, match="target size must be positive"):
        preprocess.rescale_to_longest(hammer, 0.0)


def test_rescale_of_a_point_is_refused():
    from affordance_core.cloud import ToolCloud

    point = ToolCloud(points=np.zeros((5, 3)), source="dot.ply")
    with pytest.raises(ToolInputError, match=r"dot\.ply: all points coincide"):
        preprocess.rescale_thesis(point)


def test_voxel_downsample_keeps_parts_and_unit_normals(hammer):
    out = preprocess.voxel_downsample(hammer, 0.004)
    assert 1000 < len(out) < len(hammer) / 3
    assert out.part_labels.tolist() == hammer.part_labels.tolist()
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1.0, atol=1e-9)
    # every voxel keeps its majority label: the head stays where the head was
    head = BUILTIN_TOOLS["hammer"].part(2).superquadric
    assert np.mean(head.inside_outside(out.part(2).points) < 1.3) > 0.95


def test_statistical_outlier_removal_drops_far_points(hammer):
    rng = np.random.default_rng(0)
    far = rng.uniform(-0.5, 0.5, (200, 3)) + np.array([0.0, 0.0, 1.0])
    noisy = hammer.replace(points=np.vstack([hammer.points, far]), normals=None,
                           labels=np.r_[hammer.labels, np.zeros(200, dtype=int)])
    out = preprocess.remove_statistical_outliers(noisy)
    assert not np.any(out.labels == 0)
    assert len(out) > 0.97 * len(hammer)


# The ladle's bowl is one open sheet (its back half), so which side is outward is not in its points: 86% of the
# estimated normals agree with the true ones. A built-in's cloud carries its true normals.
OPEN_SHEETS = {"ladle": "an open bowl is one sheet: 86% of the estimated normals face the true outward side"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(reason=OPEN_SHEETS[n], strict=True))
                                  if n in OPEN_SHEETS else n for n in BUILTIN_TOOLS])
def test_estimated_normals_match_the_true_outward_normals(name):
    cloud = BUILTIN_TOOLS[name].cloud(n_points=20_000)
    estimated = preprocess.estimate_normals(cloud.replace(normals=None))
    cosine = np.einsum("ij,ij->i", estimated.normals, cloud.normals)
    assert np.mean(cosine > 0) > 0.99  # oriented outward
    assert np.median(np.abs(cosine)) > 0.99  # and along the true direction


def test_estimated_normals_survive_noise():
    cloud = BUILTIN_TOOLS["hammer"].cloud(n_points=20_000)
    noisy = cloud.replace(points=cloud.points + np.random.default_rng(1).normal(scale=0.0003, size=cloud.points.shape),
                          normals=None)
    estimated = preprocess.estimate_normals(noisy)
    assert np.mean(np.einsum("ij,ij->i", estimated.normals, cloud.normals) > 0) > 0.97


def test_normals_on_a_toolweb_hammer_point_out_of_the_head(toolweb):
    cloud = preprocess.estimate_normals(load_tool(toolweb / "hammer_1_3dwh.ply"))
    # probe slightly along each normal: outward probes leave the cloud's neighbourhood
    from scipy.spatial import cKDTree

    tree = cKDTree(cloud.points)
    spacing = np.median(tree.query(cloud.points, k=2)[0][:, 1])
    out_gap = tree.query(cloud.points + 4 * spacing * cloud.normals)[0]
    in_gap = tree.query(cloud.points - 4 * spacing * cloud.normals)[0]
    assert np.mean(out_gap >= in_gap - 1e-12) > 0.9


def test_prepare_chain(toolweb):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToolDataWarning)
        raw = load_tool(toolweb / "mug_1_3dwh.ply")
    out = preprocess.prepare(raw, rescale="thesis", voxel_m=0.003, outliers=True)
    assert out.normals is not None and out.labels is not None
    # voxel means shift the centroid by well under a voxel
    np.testing.assert_allclose(out.points.mean(axis=0), 0.0, atol=0.003)
    expected = preprocess.longest_dimension_m(preprocess.rescale_thesis(raw))
    assert preprocess.longest_dimension_m(out) == pytest.approx(expected, abs=0.006)


# ---------------------------------------------------------------- scans as they come
def quiet_load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToolDataWarning)  # some ToolWeb files' zero normals
        return load_tool(path)


def far_shell(cloud, n=50, distance_m=2.0, seed=0):
    """``n`` stray points ``distance_m`` from the cloud's centre in random directions (a reflection,
    a wall): their bounding box is 4 m wide, whatever the tool."""
    direction = np.random.default_rng(seed).normal(size=(n, 3))
    return cloud.points.mean(axis=0) + distance_m * direction / np.linalg.norm(direction, axis=1, keepdims=True)


def lying_on_a_table(cloud, n_table=20_000, side_m=0.6, noise_m=0.001, occluded=True, seed=0):
    """The tool's points lying flat (thinnest principal axis up, lowest point at z = 0) and a
    ``side_m`` square table of ``n_table`` points with ``noise_m`` noise under it; ``occluded``: without
    the table's points a scanner above cannot see, those under the tool."""
    from scipy.spatial import cKDTree

    centred = cloud.points - cloud.points.mean(axis=0)
    axes = np.linalg.eigh(centred.T @ centred)[1][:, ::-1]  # longest first: the thinnest becomes z
    tool = centred @ axes
    tool[:, 2] -= tool[:, 2].min()
    rng = np.random.default_rng(seed)
    table = np.column_stack([rng.uniform(-side_m / 2, side_m / 2, (n_table, 2)), rng.normal(0.0, noise_m, n_table)])
    if occluded:
        table = table[cKDTree(tool[:, :2]).query(table[:, :2])[0] > 0.003]
    return tool, table


@pytest.mark.parametrize("scale", [1.0, 1000.0])
def test_far_outliers_are_cut_and_counted_in_any_unit(toolweb, scale):
    hammer = quiet_load(toolweb / "hammer_1_3dwh.ply")
    stray = far_shell(hammer)
    cloud = hammer.replace(points=np.vstack([hammer.points, stray]) * scale, normals=None, labels=None)
    out, n_cut = intake.cut_far_outliers(cloud)
    assert n_cut == 50  # the judgement is scale-free: the same 50 in mm
    np.testing.assert_array_equal(out.points, hammer.points * scale)


def test_prepare_scan_warns_of_the_cut_naming_the_file(toolweb):
    hammer = quiet_load(toolweb / "hammer_1_3dwh.ply")
    cloud = hammer.replace(points=np.vstack([hammer.points, far_shell(hammer)]), normals=None, labels=None)
    with pytest.warns(ToolDataWarning, match=r"hammer_1_3dwh\.ply: cut 50 far outlier points"):
        out = intake.prepare_scan(cloud)
    assert len(out) == len(hammer)


def test_a_second_object_is_refused_not_guessed(toolweb):
    hammer = quiet_load(toolweb / "hammer_1_3dwh.ply")
    # Two hammers a metre apart: neither is a few stray points.
    cloud = hammer.replace(points=np.vstack([hammer.points, hammer.points + [1.0, 0.0, 0.0]]), normals=None,
                           labels=None)
    with pytest.raises(ToolInputError, match="more than one object; crop it to the tool"):
        intake.cut_far_outliers(cloud)


# The clouds whose own flat faces come nearest a table's tests (a blade, a bent mesh spatula, a
# pan's or a plate's bottom), and a plain hammer: none loses a point.
AWKWARD = ["hammer_1", "breadknife_1", "kitchenknife_2", "meshspatula_2", "spoon_6", "tablespoon_5",
           "plate_1", "fyingpan_2", "bowl_2", "skillet_1"]


@pytest.mark.parametrize("name", AWKWARD)
def test_clean_toolweb_clouds_come_back_as_they_are(toolweb, name):
    cloud = quiet_load(toolweb / f"{name}_3dwh.ply")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ToolDataWarning)
        assert intake.prepare_scan(cloud) is cloud


@pytest.mark.parametrize("factor, unit", [(1000.0, "mm"), (100.0, "cm")])
def test_a_scan_in_other_units_is_refused_naming_the_unit(toolweb, factor, unit):
    hammer = quiet_load(toolweb / "hammer_1_3dwh.ply")
    scan = hammer.replace(points=hammer.points * factor)
    longest = preprocess.longest_dimension_m(scan)
    with pytest.raises(ToolInputError, match=rf"hammer_1_3dwh\.ply: longest side {longest:.4g} m is implausible for "
                                             rf"a hand tool .*: rerun with --units {unit}$"):
        intake.prepare_scan(scan)
    out = intake.prepare_scan(scan, units=unit)
    np.testing.assert_allclose(out.points, hammer.points, rtol=1e-12, atol=1e-12)


def test_sizes_no_unit_explains_ask_for_a_scale_factor():
    from affordance_core.cloud import ToolCloud

    grain = ToolCloud(points=np.random.default_rng(0).random((100, 3)) * 1e-5, source="dust.ply")  # 10 um
    with pytest.raises(ToolInputError, match=r"dust\.ply: .*no unit of m, cm or mm makes it one: rerun with "
                                             r"--scale FACTOR"):
        intake.prepare_scan(grain)
    assert len(intake.prepare_scan(grain, scale=1e4)) == 100  # 10 um read as 10 cm
    with pytest.raises(ToolInputError, match="not both"):
        intake.prepare_scan(grain, units="mm", scale=1e4)
    with pytest.raises(ToolInputError, match="positive number"):
        intake.prepare_scan(grain, scale=float("inf"))
    with pytest.raises(ToolInputError, match="a single point"):
        intake.prepare_scan(ToolCloud(points=[[0.0, 0.0, 0.0]], source="dot.ply"))


def test_a_table_left_in_the_scan_is_removed(toolweb):
    from scipy.spatial import cKDTree

    from affordance_core.assembly import tool_pairs
    from affordance_core.cloud import ToolCloud
    from affordance_core.materials import density_kg_m3

    hammer = quiet_load(toolweb / "hammer_1_3dwh.ply")
    tool, table = lying_on_a_table(hammer)
    scan = ToolCloud(points=np.vstack([tool, table]), labels=np.r_[hammer.labels, np.zeros(len(table), int)],
                     source="scan.ply")
    with pytest.warns(ToolDataWarning, match=r"scan\.ply: removed \d+ points of a plane under the tool"):
        out = intake.prepare_scan(scan)
    kept_tool = np.count_nonzero(out.labels > 0)
    assert kept_tool >= 0.98 * len(tool)
    assert np.count_nonzero(out.labels == 0) <= 0.01 * len(table)
    np.testing.assert_allclose(out.extent_m, np.ptp(tool, axis=0), atol=0.005)
    # The table's few points left at the tool's edge join its nearest part: the mass is the tool's own.
    stray = out.labels == 0
    labels = out.labels.copy()
    labels[stray] = out.labels[~stray][cKDTree(out.points[~stray]).query(out.points[stray])[1]]
    steel = density_kg_m3("stainless_steel")
    alone = tool_pairs(hammer.replace(points=tool), density_kg_m3=steel, grasp_label=3, action_label=2).first_model
    cleaned = tool_pairs(out.replace(labels=labels), density_kg_m3=steel, grasp_label=3, action_label=2).first_model
    assert cleaned.mass_kg == pytest.approx(alone.mass_kg, rel=0.03)


def test_a_table_seen_under_the_tool_too_keeps_the_tool(toolweb):
    # A synthetic table sampled under the tool as well (no scanner sees it there): its points under
    # the tool's outline stay as the tool's underside, all of the tool's own points stay.
    from affordance_core.cloud import ToolCloud

    hammer = quiet_load(toolweb / "hammer_1_3dwh.ply")
    tool, table = lying_on_a_table(hammer, occluded=False)
    mask = intake.support_plane(ToolCloud(points=np.vstack([tool, table])))
    assert mask is not None
    assert np.mean(mask[:len(tool)]) <= 0.02
    assert np.mean(mask[len(tool):]) >= 0.9


def test_orientation_grid_stays_bounded_over_a_huge_box(hammer):
    # Far points make the bounding box 4 m wide: the flood-fill grid coarsens to its cap, not 10 GiB.
    cloud = hammer.replace(points=np.vstack([hammer.points, far_shell(hammer, n=20)]), normals=None, labels=None)
    normals = preprocess.orient_normals_outward(cloud.points, np.tile([0.0, 0.0, 1.0], (len(cloud), 1)))
    assert normals.shape == (len(cloud), 3)

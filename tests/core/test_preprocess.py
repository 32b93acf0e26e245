import warnings

import numpy as np
import pytest

from affordance_core import preprocess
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


@pytest.mark.parametrize("name", list(BUILTIN_TOOLS))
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

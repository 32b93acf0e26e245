"""Part segmentation at concave creases: built-in tools, degenerate clouds, ToolWeb hammers."""

import warnings

import numpy as np
import pytest

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.io import load_tool
from affordance_core.evaluation import rand_index
from affordance_core.segmentation import DEFAULT_PARAMS, SegmentationParams, segment, segment_cloud
from affordance_core.segmentation.auto import AUTO_NOISY_PART_PENALTY, _auto_score, _candidates, _least_score
from affordance_core.segmentation.graph import build_graph
from affordance_core.segmentation.noise import denoised
from affordance_core.segmentation.refine import _refined
from affordance_core.tools import BUILTIN_TOOLS

# The pencil's sharpened tip starts at the body's full width: the crease between
# them is convex, so concave cuts cannot find it (auto's width-profile cut does).
# The spatula's 2.5 mm blade butts onto the rounded end of its handle: the few
# points of that end's rim make too short a concave crease for LCCP's cuts
# (Rand 0.71 clean), while the step in width is plain to auto's profile cut.
CONVEX_JUNCTION = {"pencil", "spatula"}


def noisy(cloud: ToolCloud, share: float, seed: int = 0) -> ToolCloud:
    """The cloud with Gaussian noise of ``share`` of its longest side per coordinate, normals dropped."""
    sigma = share * cloud.extent_m.max()
    points = cloud.points + np.random.default_rng(seed).normal(0.0, sigma, cloud.points.shape)
    return cloud.replace(points=points, normals=None, labels=None)


def quietly(cloud: ToolCloud, **kwargs) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToolDataWarning)
        return segment(cloud, **kwargs)


@pytest.fixture(scope="module")
def builtin_clouds():
    return {name: tool.cloud(n_points=8000, seed=1) for name, tool in BUILTIN_TOOLS.items()}


def test_rand_index_counts_agreeing_pairs():
    a = np.array([0, 0, 1, 1])
    assert rand_index(a, a) == 1.0
    assert rand_index(a, 1 - a) == 1.0  # label names do not matter
    # Pairs: (01) together in both; (23) together in a, apart in b; 4 cross pairs apart in both.
    assert rand_index(a, np.array([0, 0, 1, 2])) == pytest.approx(5 / 6)
    assert rand_index(np.zeros(4), np.arange(4)) == 0.0
    with pytest.raises(ValueError):
        rand_index(a, a[:3])


# Rand index over noise draws 0-5 (these tests use draw 0; see the README's table). 1% noise is 3.0 mm on the
# hammer claw's 12 mm thickness, under one 14 mm supervoxel; with the claw merged into the head the Rand
# index is at most 0.960. The hammer with default parameters passes on this draw (0.979; 3 of 6 draws).
NOISY_MISSES = {
    ("hammer", False, 0.01): "default parameters under 1% noise: Rand 0.936 in the cloud's own frame (any pose). "
                             "Segmented in the input's frame it was 0.979 in the built-in's axis-aligned pose but "
                             "0.937-0.955 in 6 random poses: the pass belonged to the pose",
    ("hammer", False, 0.005): "default parameters under 0.5% noise: Rand 0.950 with the AVX-512 and Haswell OpenBLAS "
                              "kernels, 0.940 with Prescott's and Sandybridge's (OPENBLAS_CORETYPE), on the same "
                              "noise draw: the pass belongs to the machine's rounding",
    ("hammer", True, 0.01): "under 1% noise the claw's split saves about what a part costs: auto's Rand over noise "
                            "draws 0-5 is 0.927-0.965, only this one (0.965) at 0.95 or more",
    ("spatula", True, 0.01): "1% noise is 2.2 mm on the 2.5 mm blade: auto's Rand over noise draws 0-5 is "
                             "0.80-0.98 (2 of 6 at 0.95 or more); draw 0 gave 0.892 on one Xeon and passed on "
                             "another, and 0.983 here since the cheaper candidate fits: it belongs to the draw",
    ("pencil", True, 0.005): "0.5% noise is 0.9 mm on a 3.6 mm radius: auto parts the tip on all 6 noise draws "
                             "but off its border (Rand 0.931-0.970, 2 of 6 at 0.95 or more; this one 0.943)",
    ("pencil", True, 0.01): "1% noise is 1.8 mm on a 3.6 mm radius: the tip (6% of the points) saves less misfit "
                            "than a part costs, and the pencil stays whole on all 6 noise draws (Rand 0.880)",
}


# A thin open shell's inside is concave, so convexity cuts part the ladle's bowl itself, as they cut ToolWeb's bowls in
# two: without noise the default parameters find the handle whole (97% of its segment's points) and the bowl in 10
# pieces (Rand 0.751), auto in 3 (0.688). The pipeline holds a built-in by its own labels.
OPEN_SHELLS = {"ladle": "convexity cuts part the bowl's concave inside: Rand 0.75 (default), 0.69 (auto) without noise"}


def _builtin_cases(auto: bool):
    for name in BUILTIN_TOOLS:
        for noise in (0.0, 0.005, 0.01):
            if name in CONVEX_JUNCTION and not auto:
                continue  # only auto's width-profile cut can part it
            reason = NOISY_MISSES.get((name, auto, noise)) or OPEN_SHELLS.get(name)
            marks = [pytest.mark.xfail(reason=reason, strict=False)] if reason else []
            yield pytest.param(name, noise, marks=marks, id=f"{name}-noise{noise}")


def _segments_builtin(truth: ToolCloud, noise: float, auto: bool) -> float:
    cloud = noisy(truth, noise) if noise else truth.replace(labels=None, normals=None)
    return rand_index(quietly(cloud, auto=auto), truth.labels)


@pytest.mark.parametrize("name, noise", list(_builtin_cases(auto=False)))
def test_builtin_tools_come_apart_at_their_concave_joins(builtin_clouds, name, noise):
    assert _segments_builtin(builtin_clouds[name], noise, auto=False) >= 0.95


@pytest.mark.parametrize("name, noise", list(_builtin_cases(auto=True)))
def test_builtin_tools_come_apart_with_auto(builtin_clouds, name, noise):
    assert _segments_builtin(builtin_clouds[name], noise, auto=True) >= 0.95


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_noisy_fryingpan_comes_apart_on_other_noise_draws(builtin_clouds, seed):
    pan = builtin_clouds["fryingpan"]
    assert rand_index(quietly(noisy(pan, 0.01, seed)), pan.labels) >= 0.95


# 0.5% noise reads 0.58 of a voxel on the pan, 0.67 on the pencil: too little to need coarser voxels, enough to
# tilt their normals. Segmented unflattened, auto fused the pan into one part on this draw (0.827) and cut
# the pencil's rod in four (0.380); the pencil may stay whole (0.880: its tip is the xfail above).
@pytest.mark.parametrize("name, seed, least", [("fryingpan", 4, 0.95), ("pencil", 7, 0.88)])
def test_noise_under_a_voxel_is_flattened_too(builtin_clouds, name, seed, least):
    truth = builtin_clouds[name]
    assert rand_index(quietly(noisy(truth, 0.005, seed), auto=True), truth.labels) >= least


def test_noisy_misfit_does_not_reward_halving_a_rod(builtin_clouds):
    # The radial distance multiplies noise by the ray's obliquity along a thin rod, so halving a noisy
    # pencil looked like a gain (0.40 with its part cost against 0.56 whole); squared closest-point misfit does not.
    pencil = noisy(builtin_clouds["pencil"], 0.01)
    points, noise_m = denoised(pencil.points)
    flat = pencil.replace(points=points)
    graph = build_graph(flat, DEFAULT_PARAMS.resolved(flat, noise_m), noise_m)
    assert graph.noise_m > 0
    whole = np.zeros(graph.n_supervoxels, dtype=np.int64)
    halves = (graph.centroid_m[:, 2] > 0.08).astype(np.int64)
    cache: dict = {}
    # Misfit alone, the part cost taken out: the halves fit no closer than the whole.
    assert _auto_score(graph, halves, cache) - AUTO_NOISY_PART_PENALTY > _auto_score(graph, whole, cache) > 0


@pytest.mark.parametrize("share", [0.0, 0.01])
def test_best_first_search_ends_where_scoring_every_candidate_would(builtin_clouds, share):
    hammer = builtin_clouds["hammer"]
    cloud = noisy(hammer, share) if share else hammer.replace(labels=None)
    points, noise_m = denoised(cloud.points)
    flat = cloud.replace(points=points)
    graph = build_graph(flat, DEFAULT_PARAMS.resolved(flat, noise_m), noise_m)
    assert graph.noisy == bool(share)
    candidates = _candidates(graph, DEFAULT_PARAMS)
    every: dict = {}
    scores = [_auto_score(graph, labels, every) for labels in candidates]
    searched: dict = {}
    index, score = _least_score(graph, candidates, searched)
    assert (index, score) == (int(np.argmin(scores)), min(scores))
    assert searched.items() <= every.items()
    assert len(searched) < len(every)  # parts of candidates that could not win were never fitted


def test_best_first_search_keeps_ties_zero_misfits_and_a_shared_cache(monkeypatch):
    # Misfits drawn from a few values (zeros, ties, sums that round: 0.1 + 0.2) per part, over random
    # candidates on a toy graph: the search must pick what scoring every candidate picks, and fit no part twice.
    from types import SimpleNamespace

    from affordance_core.segmentation import auto

    for trial in range(300):
        rng = np.random.default_rng(trial)
        n_sv = int(rng.integers(3, 8))
        sample_sv = rng.integers(0, n_sv, int(rng.integers(5, 30)))
        graph = SimpleNamespace(sample_sv=sample_sv, noisy=bool(trial % 2),
                                sample_m=np.repeat(np.arange(len(sample_sv), dtype=float)[:, None], 3, axis=1))
        misfits, fitted = {}, []

        def part_misfit(points, _graph):
            key = tuple(points[:, 0].astype(int))
            fitted.append(key)
            return misfits.setdefault(key, float(rng.choice([0.0, 0.1, 0.2, 0.1 + 0.2, 0.3])))

        monkeypatch.setattr(auto, "_part_misfit", part_misfit)
        states = {}
        for _ in range(int(rng.integers(1, 15))):
            labels = auto._canonical(rng.integers(0, int(rng.integers(1, min(4, n_sv) + 1)), n_sv))
            states.setdefault(labels.tobytes(), labels)
        candidates = list(states.values())
        cost = [None, 0.0, 0.02, 0.04][trial % 4]
        every: dict = {}
        scores = [auto._auto_score(graph, labels, every, cost) for labels in candidates]
        expected = (int(np.argmin(scores)), min(scores))
        fitted.clear()
        assert auto._least_score(graph, candidates, {}, cost) == expected
        assert len(fitted) == len(set(fitted))
        half = dict(list(every.items())[: len(every) // 2])  # as segment_by_part_cost shares one cache
        assert auto._least_score(graph, candidates, half, cost) == expected


def test_a_stray_point_does_not_stop_the_cuts(builtin_clouds):
    hammer = builtin_clouds["hammer"]
    stray = np.array([[0.0, 0.05, 0.15]])  # 3.4 cm off the handle's side: a supervoxel of its own
    cloud = hammer.replace(points=np.vstack([hammer.points, stray]), normals=None, labels=None)
    assert rand_index(quietly(cloud), np.r_[hammer.labels, 1]) >= 0.95


def test_superquadric_fits_move_a_blurred_border_back(builtin_clouds):
    hammer = builtin_clouds["hammer"]
    points, noise_m = denoised(noisy(hammer, 0.01).points)
    assert noise_m > 0.002
    # The handle's top 2 cm (below its crease with the head at z = 0.272 m) given to the head, as a
    # blurred crease does; the fits take ~400 points back, leaving ~80 within a noise sigma of the crease.
    handle = hammer.labels == 1
    labels = np.where(handle & (hammer.points[:, 2] > 0.252), 2, hammer.labels) - 1
    refined = _refined(points, labels, voxel_m=1.5 * noise_m)
    assert np.count_nonzero((refined == 0) != handle) < np.count_nonzero((labels == 0) != handle) / 3


def test_true_normals_are_used_when_given(builtin_clouds):
    hammer = builtin_clouds["hammer"]
    labels = segment(hammer.replace(labels=None))
    assert rand_index(labels, hammer.labels) >= 0.95
    assert labels.dtype == np.int64 and labels.min() == 0 and len(labels) == len(hammer)


def test_segment_cloud_labels_from_one(builtin_clouds):
    cloud = segment_cloud(builtin_clouds["fryingpan"].replace(labels=None))
    assert cloud.part_labels.tolist() == [1, 2]


def test_too_few_points_is_one_segment_with_a_warning():
    cloud = ToolCloud(points=np.random.default_rng(0).random((20, 3)) * 0.1)
    with pytest.warns(ToolDataWarning, match="too few"):
        labels = segment(cloud, auto=True)
    assert labels.tolist() == [0] * 20


def test_a_convex_blob_is_one_segment_with_a_warning():
    direction = np.random.default_rng(0).normal(size=(5000, 3))
    sphere = ToolCloud(points=0.05 * direction / np.linalg.norm(direction, axis=1, keepdims=True), name="sphere")
    for auto in (False, True):
        with pytest.warns(ToolDataWarning, match="sphere: .*one segment"):
            labels = segment(sphere, auto=auto)
        assert not labels.any()


def test_coincident_points_do_not_crash():
    with pytest.warns(ToolDataWarning, match="one segment"):
        labels = segment(ToolCloud(points=np.ones((200, 3))))
    assert not labels.any()


def test_params_are_validated(builtin_clouds):
    cloud = builtin_clouds["hammer"].replace(labels=None)
    with pytest.raises(ToolInputError, match="voxel_m must be positive"):
        segment(cloud, voxel_m=-0.001)
    with pytest.raises(ToolInputError, match="seed_m"):
        segment(cloud, voxel_m=0.004, seed_m=0.002)
    with pytest.raises(TypeError):
        segment(cloud, voxel=0.003)  # not a parameter: names carry units
    assert isinstance(DEFAULT_PARAMS, SegmentationParams)
    with pytest.raises(AttributeError):
        DEFAULT_PARAMS.voxel_m = 0.01  # frozen


# (grasp, action) = (handle grip, head) labels, as in test_model_fit.py.
TOOLWEB_HEAD_HANDLE = {"hammer_8": (1, 2), "mallet_1": (1, 2), "hammer_2": (4, 1)}


@pytest.mark.parametrize("name", list(TOOLWEB_HEAD_HANDLE))
def test_toolweb_hammer_head_and_handle_come_apart(toolweb, name):
    cloud = load_tool(toolweb / f"{name}_3dwh.ply")
    labels = quietly(cloud.replace(labels=None), auto=True)
    grip, head = TOOLWEB_HEAD_HANDLE[name]
    counts = np.bincount(labels[cloud.labels == grip])
    assert counts.max() >= 0.6 * counts.sum(), counts  # the grip lies in one segment...
    assert np.mean(labels[cloud.labels == head] != counts.argmax()) >= 0.6  # ...and the head outside it
    assert 2 <= labels.max() + 1 <= 4


def test_far_outliers_are_left_out_of_the_grids(builtin_clouds):
    # 50 points 2 m off in all directions would stretch every grid over a 4 m box (and the default
    # voxel with it); the body is segmented alone and each stray point takes its nearest point's label.
    hammer = builtin_clouds["hammer"].replace(normals=None, labels=None)
    direction = np.random.default_rng(0).normal(size=(50, 3))
    stray = hammer.points.mean(axis=0) + 2.0 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    cloud = hammer.replace(points=np.vstack([hammer.points, stray]))
    with pytest.warns(ToolDataWarning, match="50 far outlier points left out"):
        labels = segment(cloud)
    assert np.array_equal(labels[:len(hammer)], quietly(hammer))


def test_a_grid_too_fine_for_memory_is_refused(builtin_clouds):
    hammer = builtin_clouds["hammer"].replace(normals=None, labels=None)
    with pytest.raises(ToolInputError, match="grid cells .*use a coarser voxel_m"):
        segment(hammer, voxel_m=1e-5, seed_m=1e-4)  # a 2.4e12-cell flood fill

"""Part segmentation of a tool cloud at its concave creases (CPC/LCCP-style).

The pipeline follows Constrained Planar Cuts (Schoeler et al., CVPR 2015) and
its LCCP merging (Stein et al., CVPR 2014), vectorised with numpy/scipy
(far outliers are left out first, so that no grid spans their bounding box):

0. a cloud whose noise exceeds its point spacing and about half a voxel is
   flattened (each point projected on its neighbours' plane) and gets voxels
   wider than the noise;
1. a voxel grid of side ``voxel_m``: one centroid and one normal per voxel
   (normals estimated from the points of each 3x3x3 voxel block when the
   cloud has none, oriented outward by a flood fill of the outside and
   propagated across walls too thin to tell their sides);
2. supervoxels (VCCS-like): seeds on a ``seed_m`` grid, voxels clustered by
   spatial plus normal distance, then split into connected pieces;
3. the supervoxel adjacency graph and each edge's convexity from the
   normals and centroids, with LCCP's sanity criterion and a step check;
4. LCCP: segments are the components joined by convex edges;
5. cuts: a segment whose parts still leak into each other through a few
   convex edges is bisected along its spectral (Fiedler) ordering, with
   concave edges weighing little, where the cut's edges are mostly concave:
   the graph analogue of CPC's concavity-weighted planes;
6. tiny segments merge into the neighbour they share most border with;
7. on a noisy cloud (0), the borders move to where the parts' fitted
   superquadrics meet, point by point.

``segment(cloud, auto=True)`` runs stages 4-6 at several concavity
tolerances, merges each result down through 4..1 segments (weakest border
first) and keeps the candidate whose parts superquadrics explain best per
part used (on a noisy cloud: by squared closest-point misfit, with cuts of
weaker concavity among the candidates); where one part wins, a cut across
the long axis at the width profile's knee gets a try.
Everything is vectorised over points; loops run over supervoxels, segments
and candidates.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import eigsh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.preprocess import ORIENT_MAX_CELLS, far_outliers, in_principal_frame, point_spacing_m
from affordance_core.superquadric import Superquadric

MIN_POINTS = 50
GRID_TURN = Rotation.from_rotvec(np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)).as_matrix()
"""A fixed turn, 1 rad about (1, 2, 3), from the cloud's principal axes to the voxel grid's. The cloud
is segmented in its own frame, so a turned scan gets the same segments; a grid along those axes lies
along a tool's flat faces, and one off by a hair aliases them (the built-in hammer: Rand 0.95,
against 0.98-0.99 in random poses)."""
"""Clouds with fewer points are returned as one segment."""
# A segment merged into its nearest neighbour is looked up in one tree of all supervoxels while it
# has fewer members than this; a larger one in a tree of the others (k nearest grows with it).
ISLAND_QUERY_MAX = 64
# Default grid, from the tool's size and sampling (see SegmentationParams).
VOXELS_PER_LENGTH = 160.0
VOXEL_RANGE_M = (0.0008, 0.003)
SEED_VOXELS = 4.0
SPACING_VOXELS = 1.2
# Noise: clean sampled surfaces score < 0.01; noise of 0.2% of the size ~0.03, of 1% 0.05-0.15.
NOISY_VARIATION = 0.02
DENOISE_NEIGHBOURS = 48
DENOISE_PASSES = 5
NOISE_VOXELS = 1.5  # voxels at least this many noise sigmas wide
# A noisy cloud is flattened and judged for noise once its noise (as estimated) reaches this share of the
# default voxel: clean ToolWeb scans that look noisy read 0.19-0.54 and keep the clean path (and its
# speed); under 0.5-1% noise they read 0.36-1.04, and below 2/3 (where voxels need no coarsening) the
# unflattened noisy normals split a pencil's rod or fuse a pan into one part.
FLATTEN_NOISE_VOXELS = 0.55
# auto
AUTO_MAX_SEGMENTS = 4  # more rarely are distinct tool parts
AUTO_TOLERANCES_DEG = (10.0, 20.0, 35.0)  # concavity tolerances tried: ever sharper creases only
AUTO_SAMPLE_POINTS = 4000  # points standing for the cloud when fitting parts
AUTO_FIT_POINTS = 400  # points per part fitted when scoring (the fit's cost grows with them)
AUTO_MISFIT_SHARE = 0.02  # misfit is clipped at this share of the tool's longest side, and measured in it
AUTO_NOISE_CLIP = 4.0  # ... or clipped at this many noise sigmas, if more
AUTO_PART_PENALTY = 0.04  # clean clouds: mean clipped misfit an extra part must save
# Noisy clouds (see _part_misfit): the mean squared misfit, in (2% of the length)^2, an extra part must
# save, chosen on the ToolWeb clouds under 1% noise (benchmarks/segmentation.py --noise 0.01), where
# 0.016-0.030 score alike and lower costs split too often.
AUTO_NOISY_PART_PENALTY = 0.020
# Noisy clouds: the denoising rounds creases, so cuts with fewer concave edges are candidates too.
AUTO_NOISY_CUT_SCORES = (0.45, 0.3)
PROFILE_ELONGATION = 2.5  # width-profile cuts only for tools this many times longer than wide
PROFILE_BINS = 40
PROFILE_MIN_BINS = 3  # the shortest end a profile cut leaves, in bins
# noisy clouds: borders re-placed by superquadric fits
REFINE_PASSES = 3  # fit, reassign; a border blurred by 1 cm settles within 2-3
# Subsets fitted per part of a noisy cloud, the closer fit kept: a 400-point fit of a long noisy part now
# and then lands in a worse minimum (a hammer handle at 1% noise: 1.2 mm RMS instead of 0.55), which
# would move borders and, when scoring candidates, rank them by luck.
NOISY_FIT_TRIES = 2
# Closest-point distances on noisy clouds are to a fit's surface sampled every half voxel: a point on
# the surface is then < 1/4 voxel (0.4 sigma) off a sample.
SURFACE_SPACING_VOXELS = 0.5
SURFACE_MAX_SAMPLES = 20_000  # per part (a 24 cm pan at half its 6 mm voxels needs ~12,000)
# Memory: the normal orientation's flood fill is the one dense grid, over the cloud's bounding box at
# voxel_m plus margins. At the default voxels a hand tool needs at most ~5 million cells (160 along its
# longest side); a grid over preprocess.ORIENT_MAX_CELLS (~300 MB) is refused rather than allowed to
# exhaust memory.
PROBE_CHUNK = 20_000  # voxels marched outward at a time (60 steps x 3 coordinates each)


@dataclass(frozen=True)
class SegmentationParams:
    """CPC/LCCP parameters; lengths in metres, angles in degrees.

    voxel_m: voxel grid side; None: the tool's longest side / 160, within
    0.8-3 mm (2.4 mm for a 38 cm hammer, 0.8 mm for a 13 cm spoon, so a 3 mm
    thin spoon still spans voxels), and at least 1.2 point spacings and 1.5
    noise sigmas. seed_m: supervoxel seed spacing; None: 4 voxels.
    normal_importance: weight of the normal distance against the spatial one
    (distance measured in seed radii) when clustering supervoxels.
    concavity_tolerance_deg: edges whose normals differ by less are flat
    (convex) whatever their sign. sanity_deg: LCCP's sanity angle (edges that
    look convex only because of a step or a thin gap are invalid; LCCP's 60
    rejects the diagonal neighbours on a thin round handle).
    smoothness: an edge whose centroids are offset along the mean normal by
    more than this share of their distance is a step, not a smooth join.
    min_cut_score: least share of concave (by weight) edges a cut must have.
    max_cuts: most bisections performed. min_segment_points: segments with
    fewer points merge into a neighbour.
    """

    voxel_m: float | None = None
    seed_m: float | None = None
    normal_importance: float = 4.0
    concavity_tolerance_deg: float = 10.0
    sanity_deg: float = 15.0
    smoothness: float = 0.6
    min_cut_score: float = 0.6
    max_cuts: int = 6
    min_segment_points: int = 0  # 0: 2% of the cloud's points
    part_cost: float | None = None  # auto's cost of an extra part; None: AUTO_PART_PENALTY, or the noisy one

    def resolved(self, cloud: ToolCloud, noise_m: float = 0.0) -> "SegmentationParams":
        """These parameters with voxel_m and seed_m filled in for this cloud (of this noise, m)."""
        voxel = self.voxel_m
        if voxel is None:
            voxel = float(np.clip(cloud.extent_m.max() / VOXELS_PER_LENGTH, *VOXEL_RANGE_M))
            # Voxels must be wider than the point spacing or the surface falls apart into
            # islands, and than the noise or their normals point anywhere.
            voxel = max(voxel, SPACING_VOXELS * point_spacing_m(cloud.points), NOISE_VOXELS * noise_m)
        seed = self.seed_m if self.seed_m is not None else SEED_VOXELS * max(voxel, 1e-9)
        return replace(self, voxel_m=voxel, seed_m=seed)


DEFAULT_PARAMS = SegmentationParams()


# ---------------------------------------------------------------- public API
def segment(cloud: ToolCloud, *, auto: bool = False, params: SegmentationParams | None = None,
            **overrides) -> np.ndarray:
    """Part labels 0..k-1 (N,) for the cloud's points, from its geometry alone (any labels ignored).

    Keyword overrides (``voxel_m``, ``seed_m``, ``concavity_tolerance_deg``,
    ``min_cut_score``, ``max_cuts``, ``min_segment_points``, ``smoothness``,
    ...) replace fields of ``params`` (default :data:`DEFAULT_PARAMS`).
    The cloud's normals are used when it has them, else estimated. auto:
    search the concavity tolerance (on a noisy cloud also the min cut score)
    and the number of parts (1-4) and keep the candidate superquadrics explain
    best (see :func:`_auto_labels`). On a
    cloud flattened for its noise (step 0 above) the borders found at creases
    are then re-placed by the parts' superquadric fits (:func:`_refined`). A cloud
    too small to segment, or with no concave crease closing around a part,
    comes back as one segment with a ``ToolDataWarning``. Far outliers
    (:func:`~affordance_core.preprocess.far_outliers`) are left out, with a
    ``ToolDataWarning``, and take the label of their nearest point, so that no
    grid spans their bounding box. Bad parameters, or a grid too fine for
    memory (``ORIENT_MAX_CELLS``), raise ``ToolInputError``.
    """
    return _segmented(cloud, auto, replace(params or DEFAULT_PARAMS, **overrides), (None,))[None]


def segment_by_part_cost(cloud: ToolCloud, part_costs, params: SegmentationParams | None = None,
                         **overrides) -> dict[float, np.ndarray]:
    """``segment(cloud, auto=True)`` at each of several part costs (see ``SegmentationParams.part_cost``),
    the graph, the candidates and their fits shared: what cross-validating the cost needs."""
    return _segmented(cloud, True, replace(params or DEFAULT_PARAMS, **overrides), tuple(part_costs))


def _segmented(cloud: ToolCloud, auto: bool, params: SegmentationParams, part_costs: tuple) -> dict:
    where = cloud.source or cloud.name
    if len(cloud) < MIN_POINTS:
        warnings.warn(f"{where}: {len(cloud)} points are too few to segment; one segment",
                      ToolDataWarning, stacklevel=3)
        return {cost: np.zeros(len(cloud), dtype=np.int64) for cost in part_costs}
    # Far stray points would stretch the grids (and the default voxel) over their bounding box,
    # and tilt the principal frame: segment the tool's body alone; each stray point takes the
    # label of the body's nearest point.
    far = far_outliers(cloud.points)[0]
    if far.any():
        warnings.warn(f"{where}: {int(far.sum())} far outlier points left out of the segmentation "
                      "(labelled as their nearest point)", ToolDataWarning, stacklevel=3)
        body = np.flatnonzero(~far)
        body_labels = _segmented(cloud.select(body), auto, params, part_costs)  # the body has no far points
        nearest = cKDTree(cloud.points[body]).query(cloud.points[far])[1]
        labelled = {}
        for cost, labels_of_body in body_labels.items():
            labels = np.empty(len(cloud), dtype=np.int64)
            labels[body], labels[far] = labels_of_body, labels_of_body[nearest]
            labelled[cost] = labels
        return labelled
    own, _, _ = in_principal_frame(cloud.replace(labels=None))
    cloud = own.replace(points=own.points @ GRID_TURN, normals=None if own.normals is None else own.normals @ GRID_TURN)
    points, noise_m = denoised(cloud.points)
    flat = cloud.replace(points=points)
    resolved = params.resolved(flat)
    if params.voxel_m is None and noise_m >= FLATTEN_NOISE_VOXELS * resolved.voxel_m:
        # Segment the flattened points on a grid wider than the noise, and judge parts for noise.
        cloud, params = flat, params.resolved(flat, noise_m)
    else:
        # A clean cloud's points come back from denoised as they were, and so are resolved already.
        params, noise_m = (resolved if points is cloud.points else params.resolved(cloud)), 0.0
    _check(params, cloud)
    graph = build_graph(cloud, params, noise_m)
    if graph.n_supervoxels < 3:
        warnings.warn(f"{where}: the cloud spans fewer than 3 supervoxels at seed {params.seed_m} m; "
                      "one segment", ToolDataWarning, stacklevel=3)
        return {cost: np.zeros(len(cloud), dtype=np.int64) for cost in part_costs}
    cache: dict[bytes, float] = {}
    out = {}
    for cost in part_costs:
        if auto:
            tuned = params if cost is None else replace(params, part_cost=cost)
            sv_labels, at_creases = _auto_labels(graph, tuned, cache)
        else:
            sv_labels, at_creases = _segment_graph(graph, params), True
        labels = _compact(sv_labels[graph.point_sv])
        refine = graph.noisy and at_creases and labels.max() > 0
        if refine:
            labels = _refined(cloud.points, labels, params.voxel_m)
        if labels.max() == 0 and len(part_costs) == 1:
            reason = "the parts' superquadric fits took all points into one" if refine else \
                "no concave crease separates parts" if not graph.concave.any() else \
                "no concave crease closes around a part"
            warnings.warn(f"{where}: {reason}; one segment", ToolDataWarning, stacklevel=3)
        out[cost] = labels
    return out


def segment_cloud(cloud: ToolCloud, *, auto: bool = False, **kwargs) -> ToolCloud:
    """The cloud with its labels replaced by :func:`segment`'s (numbered from 1, like ToolWeb)."""
    return cloud.replace(labels=segment(cloud, auto=auto, **kwargs) + 1)


def rand_index(a: np.ndarray, b: np.ndarray) -> float:
    """Rand index of two labelings (N,): the share of point pairs on which they agree.

    From the contingency table, so exact and O(N): pairs together in both,
    plus pairs apart in both, over all pairs.
    """
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    if len(a) != len(b):
        raise ValueError(f"labelings differ in length: {len(a)} and {len(b)}")
    n = len(a)
    if n < 2:
        return 1.0
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    table = np.bincount(ia.ravel() * (ib.max() + 1) + ib.ravel()).astype(np.float64)

    def pairs(counts):
        return float(np.sum(counts * (counts - 1) / 2))

    total = n * (n - 1) / 2
    both, in_a, in_b = pairs(table), pairs(np.bincount(ia.ravel()).astype(float)), \
        pairs(np.bincount(ib.ravel()).astype(float))
    return (total + 2 * both - in_a - in_b) / total


def surface_variation(points: np.ndarray, k: int = 12) -> float:
    """Median over 2,000 sampled points of lambda_min / sum(lambda) of their k neighbours (0: flat, 1/3: blob).

    Sampled surfaces are near 0; noise larger than the point spacing makes each
    neighbourhood a 3D blob.
    """
    if len(points) <= k:
        return 0.0
    sample = points[np.random.default_rng(0).choice(len(points), size=min(2000, len(points)), replace=False)]
    _, near = cKDTree(points).query(sample, k=k)
    patch = points[near] - points[near].mean(axis=1, keepdims=True)
    values = np.linalg.eigvalsh(np.einsum("nki,nkj->nij", patch, patch))
    return float(np.median(values[:, 0] / np.maximum(values.sum(axis=1), 1e-30)))


def denoised(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The points, each projected on the plane of its 48 neighbours while the cloud looks noisy.

    Noise above the point spacing turns a surface into a shell a few voxels
    thick whose normals point anywhere; averaging pulls it back to a surface
    (shrinking a curved surface by ~r^2/4R, under 1 mm on a hammer handle).
    Clean clouds are returned as they are. Also returns the noise estimate, m:
    the RMS move of the first pass (0 for a clean cloud).
    """
    noise_m = 0.0
    for _ in range(DENOISE_PASSES):
        if not _looks_noisy(points) or len(points) <= DENOISE_NEIGHBOURS:
            break
        _, near = cKDTree(points).query(points, k=DENOISE_NEIGHBOURS)
        patch = points[near]
        mean = patch.mean(axis=1)
        centred = patch - mean[:, None, :]
        normal = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))[1][:, :, 0]
        # Move along the local normal only: a plain neighbour mean would also pull points into clumps.
        offset = np.einsum("ij,ij->i", points - mean, normal)
        noise_m = noise_m or float(np.sqrt(np.mean(offset ** 2)))
        points = points - offset[:, None] * normal
    return points, noise_m


def _looks_noisy(points: np.ndarray) -> bool:
    """Whether neighbourhoods are blobs at the smallest scales (5 and 12 neighbours).

    Noise above the point spacing thickens every neighbourhood, however small;
    a thin wall with both faces sampled, or clumped samples, thicken only the
    larger ones, and flattening those would fuse a knife blade's two faces.
    """
    return all(surface_variation(points, k) > NOISY_VARIATION for k in (5, 12))


# ---------------------------------------------------------------- graph
@dataclass(frozen=True, eq=False)
class SupervoxelGraph:
    """Supervoxels and their adjacency, the input to the cutting stage.

    point_sv (N,): each point's supervoxel. centroid_m (S, 3), normal (S, 3),
    n_points (S,). edges (E, 2) with i < j; contact (E,) voxel pairs touching
    across the edge; angle_deg (E,) between the two normals; convex_sign (E,)
    > 0 where the join is convex (LCCP); valid (E,) passing the sanity and
    step checks. sample_m / sample_sv: a fixed subsample of points (m) and
    their supervoxels, for fitting parts. longest_m: the cloud's longest side.
    voxel_m: the voxel side. noise_m: the noise estimated in the cloud before
    it was flattened (0 for a clean cloud).
    """

    point_sv: np.ndarray
    centroid_m: np.ndarray
    normal: np.ndarray
    n_points: np.ndarray
    edges: np.ndarray
    contact: np.ndarray
    angle_deg: np.ndarray
    convex_sign: np.ndarray
    valid: np.ndarray
    sample_m: np.ndarray
    sample_sv: np.ndarray
    longest_m: float
    voxel_m: float
    noise_m: float = 0.0

    @property
    def n_supervoxels(self) -> int:
        return len(self.n_points)

    @cached_property
    def centroid_tree(self) -> cKDTree:
        return cKDTree(self.centroid_m)

    @property
    def noisy(self) -> bool:
        """Whether the cloud was flattened for its noise (see :func:`denoised`)."""
        return self.noise_m > 0

    @property
    def concave(self) -> np.ndarray:
        return ~self.convex_with(DEFAULT_PARAMS.concavity_tolerance_deg)

    def convex_with(self, tolerance_deg: float) -> np.ndarray:
        """Edges LCCP joins at this concavity tolerance (degrees)."""
        return self.valid & ((self.convex_sign > 0) | (self.angle_deg < tolerance_deg))


def build_graph(cloud: ToolCloud, params: SegmentationParams, noise_m: float = 0.0) -> SupervoxelGraph:
    """Voxels, normals, supervoxels and their adjacency with edge convexity (noise_m: see the graph)."""
    point_voxel, voxel_key = _voxelise(cloud.points, params.voxel_m)
    n_vox = len(voxel_key)
    counts = np.bincount(point_voxel, minlength=n_vox).astype(np.float64)
    centroid = _group_sum(point_voxel, cloud.points, n_vox) / counts[:, None]
    vedges = _voxel_adjacency(voxel_key, cloud.source or cloud.name)
    if cloud.normals is not None:
        normal = _voxel_normals(point_voxel, cloud.normals, n_vox)
    else:
        normal = _estimated_normals(point_voxel, cloud.points, vedges, n_vox, centroid)
        normal = _orient(voxel_key, centroid, normal, vedges, params.voxel_m, cloud.source or cloud.name)
    voxel_sv = _supervoxels(centroid, normal, counts, vedges, params)
    n_sv = int(voxel_sv.max()) + 1
    sv_points = np.bincount(voxel_sv, weights=counts, minlength=n_sv)
    sv_centroid = _group_sum(voxel_sv, centroid * counts[:, None], n_sv) / sv_points[:, None]
    sv_normal = _unit(_group_sum(voxel_sv, normal * counts[:, None], n_sv))
    edges, contact = _sv_adjacency(voxel_sv, vedges, n_sv)
    angle, sign, valid = _edge_convexity(sv_centroid, sv_normal, edges, params)
    point_sv = voxel_sv[point_voxel]
    # A fixed random subsample of points stands for each part when fitting superquadrics (auto).
    sample = np.random.default_rng(0).choice(len(cloud), size=min(AUTO_SAMPLE_POINTS, len(cloud)), replace=False)
    return SupervoxelGraph(point_sv=point_sv, centroid_m=sv_centroid, normal=sv_normal,
                           n_points=sv_points, edges=edges, contact=contact, angle_deg=angle,
                           convex_sign=sign, valid=valid, sample_m=cloud.points[sample],
                           sample_sv=point_sv[sample], longest_m=float(cloud.extent_m.max()),
                           voxel_m=params.voxel_m, noise_m=noise_m)


def _voxelise(points: np.ndarray, voxel_m: float):
    """Each point's voxel (N,) and the occupied voxels' integer keys (V, 3), sorted."""
    key = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    voxel_key, point_voxel = np.unique(key, axis=0, return_inverse=True)
    return point_voxel.ravel(), voxel_key


def _linear(keys: np.ndarray, dims: np.ndarray) -> np.ndarray:
    return (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]


def _voxel_adjacency(voxel_key: np.ndarray, where: str | None = None) -> np.ndarray:
    """(E, 2) pairs of 26-connected voxels, each pair once."""
    shifted = voxel_key + 1  # a one-voxel margin keeps neighbour keys in range
    dims = shifted.max(axis=0) + 2
    if float(np.prod(dims.astype(float))) >= 2.0 ** 62:  # linear keys would overflow int64
        raise ToolInputError(where, f"the cloud spans {' x '.join(map(str, dims))} voxels; "
                                    "use a coarser voxel_m")
    lin = _linear(shifted, dims)  # sorted, as np.unique sorts keys lexicographically
    offsets = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                        if (i, j, k) > (0, 0, 0)])
    pairs = []
    for offset in offsets:  # 13 half-neighbourhood offsets, not points
        target = lin + _linear(offset[None, :], dims)[0]
        pos = np.clip(np.searchsorted(lin, target), 0, len(lin) - 1)
        hit = lin[pos] == target
        pairs.append(np.column_stack([np.flatnonzero(hit), pos[hit]]))
    return np.vstack(pairs)


def _group_sum(group: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    return np.column_stack([np.bincount(group, weights=values[:, i], minlength=n) for i in range(values.shape[1])])


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.maximum(length, 1e-12)


def _voxel_normals(point_voxel: np.ndarray, normals: np.ndarray, n_vox: int) -> np.ndarray:
    summed = _group_sum(point_voxel, normals, n_vox)
    first = normals[np.unique(point_voxel, return_index=True)[1]]
    # Both faces of a wall thinner than a voxel cancel; keep one of them.
    return np.where(np.linalg.norm(summed, axis=1, keepdims=True) > 1e-3, _unit(summed), first)


def _estimated_normals(point_voxel, points, vedges, n_vox, centroid) -> np.ndarray:
    """Voxel normals from the covariance of the raw points in each voxel's 3x3x3 block, oriented outward."""
    local = points - centroid[point_voxel]  # centred per voxel keeps the sums well conditioned
    outer = (local[:, :, None] * local[:, None, :]).reshape(-1, 9)
    stats = np.column_stack([np.ones(len(points)), local, outer])
    per_voxel = _group_sum(point_voxel, stats, n_vox)
    # Re-centre each neighbour's sums on this voxel's centroid before adding them up.
    a, b = np.concatenate([vedges[:, 0], vedges[:, 1]]), np.concatenate([vedges[:, 1], vedges[:, 0]])
    shift = centroid[b] - centroid[a]  # neighbour centroid relative to this voxel's
    n_b, s_b, q_b = per_voxel[b, 0], per_voxel[b, 1:4], per_voxel[b, 4:].reshape(-1, 3, 3)
    s_shift = s_b + n_b[:, None] * shift
    q_shift = q_b + shift[:, :, None] * s_b[:, None, :] + s_b[:, :, None] * shift[:, None, :] + \
        n_b[:, None, None] * shift[:, :, None] * shift[:, None, :]
    total = per_voxel.copy()
    total[:, 0] += np.bincount(a, weights=n_b, minlength=n_vox)
    total[:, 1:4] += _group_sum(a, s_shift, n_vox)
    total[:, 4:] += _group_sum(a, q_shift.reshape(-1, 9), n_vox)
    count = total[:, 0]
    mean = total[:, 1:4] / count[:, None]
    cov = total[:, 4:].reshape(-1, 3, 3) / count[:, None, None] - mean[:, :, None] * mean[:, None, :]
    return np.linalg.eigh(cov)[1][:, :, 0]


def _check_grid(shape: np.ndarray, voxel_m: float, where: str | None) -> None:
    """Refuse a dense grid of more than ``ORIENT_MAX_CELLS`` cells (``shape``, of side ``voxel_m``)."""
    cells = float(np.prod(np.asarray(shape, dtype=float)))
    if cells > ORIENT_MAX_CELLS:
        size = " x ".join(f"{n * voxel_m:.3g}" for n in shape)
        raise ToolInputError(where, f"orienting normals over {size} m at voxel_m {voxel_m:.3g} m needs "
                                    f"{cells:.3g} grid cells (at most {ORIENT_MAX_CELLS:.3g}): use a coarser "
                                    "voxel_m, or cut the cloud to the tool")


def _orient(voxel_key: np.ndarray, centroid: np.ndarray, normal: np.ndarray, vedges: np.ndarray,
            voxel_m: float, where: str | None = None) -> np.ndarray:
    """Flip voxel normals (V, 3) outward, and consistently across walls thinner than a few voxels.

    As in :func:`~affordance_core.preprocess.orient_normals_outward`, the empty
    space connected to the grid border is flood-filled and each voxel marches
    along +n and -n: the side reaching outside sooner is outward. Where the two
    tie (a knife blade, a spoon: both faces in one voxel) a flip there would
    read as a crease, so those voxels take the orientation of their oriented
    neighbours instead, propagated through the voxel graph.
    """
    margin = 4
    grid_key = voxel_key + margin
    shape = voxel_key.max(axis=0) + 2 * margin + 1
    _check_grid(shape, voxel_m, where)
    occupied = np.zeros(shape, dtype=bool)
    occupied[tuple(grid_key.T)] = True
    # Two dilations close the holes of a sparse random sampling (up to ~4 voxels wide):
    # through a hole the outside floods the inside, and every voxel then looks outward both ways.
    occupied = ndimage.binary_dilation(occupied, iterations=2)
    regions, _ = ndimage.label(~occupied)
    outside = regions == regions[0, 0, 0]
    steps = np.arange(1, 61) * 0.5  # in voxels: half-voxel steps out to 30 voxels
    local = (centroid - centroid.min(axis=0)) / voxel_m + margin

    def first_outside(direction):
        found = np.empty(len(local), dtype=np.int64)
        for start in range(0, len(local), PROBE_CHUNK):  # chunks bound the probes' memory
            part = slice(start, start + PROBE_CHUNK)
            probe = local[part, None, :] + steps[None, :, None] * direction[part, None, :]
            cell = np.clip(np.floor(probe).astype(np.int64), 0, shape - 1)
            hit = outside[cell[..., 0], cell[..., 1], cell[..., 2]]
            found[part] = np.where(hit.any(axis=1), hit.argmax(axis=1), len(steps))
        return found

    forward, backward = first_outside(normal), first_outside(-normal)
    sign = np.where(np.abs(backward - forward) >= 3, np.sign(backward - forward), 0).astype(np.float64)
    n = len(normal)
    a, b = vedges[:, 0], vedges[:, 1]
    dot = np.einsum("ij,ij->i", normal[a], normal[b])
    agree = sparse.csr_matrix((np.r_[dot, dot], (np.r_[a, b], np.r_[b, a])), shape=(n, n))
    # A piece of the cloud with no decided voxel (all thin wall) starts from its first voxel.
    _, piece = connected_components(agree, directed=False)
    decided = np.bincount(piece, weights=np.abs(sign), minlength=piece.max() + 1) > 0
    first = np.unique(piece, return_index=True)[1]
    sign[first[~decided]] = 1.0
    # Grow the oriented set one voxel ring per pass.
    while not sign.all():
        vote = agree @ sign
        grow = (sign == 0) & (np.abs(vote) > 1e-3)
        if not grow.any():  # left only with voxels at right angles to all their neighbours
            sign[sign == 0] = 1.0
            break
        sign[grow] = np.sign(vote[grow])
    return normal * sign[:, None]


def _supervoxels(centroid, normal, counts, vedges, params: SegmentationParams) -> np.ndarray:
    """Voxel -> supervoxel (V,): SLIC-like clustering on seeds from a seed_m grid, made connected."""
    seed_key = np.floor((centroid - centroid.min(axis=0)) / params.seed_m).astype(np.int64)
    _, cell = np.unique(seed_key, axis=0, return_inverse=True)
    cell = cell.ravel()
    n_cells = int(cell.max()) + 1
    cell_centre = _group_sum(cell, centroid, n_cells) / np.bincount(cell, minlength=n_cells)[:, None]
    # The seed of a cell is its voxel nearest the cell's mean.
    gap = np.linalg.norm(centroid - cell_centre[cell], axis=1)
    order = np.lexsort((gap, cell))
    seed = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
    seed_pos, seed_normal = centroid[seed], normal[seed]
    k = min(8, len(seed))
    spatial = 1.0 / (3.0 * params.seed_m ** 2)
    for _ in range(3):
        _, near = cKDTree(seed_pos).query(centroid, k=k)
        near = near.reshape(len(centroid), k)
        d_space = np.sum((centroid[:, None, :] - seed_pos[near]) ** 2, axis=2) * spatial
        d_normal = 1.0 - np.einsum("vj,vkj->vk", normal, seed_normal[near])
        choice = near[np.arange(len(centroid)), np.argmin(d_space + params.normal_importance * d_normal, axis=1)]
        used, assign = np.unique(choice, return_inverse=True)
        assign = assign.ravel()
        weight = np.bincount(assign, weights=counts)
        seed_pos = _group_sum(assign, centroid * counts[:, None], len(used)) / weight[:, None]
        seed_normal = _unit(_group_sum(assign, normal * counts[:, None], len(used)))
    # Nearest-seed clusters may jump a thin gap; split them into connected pieces.
    same = assign[vedges[:, 0]] == assign[vedges[:, 1]]
    e = vedges[same]
    n = len(centroid)
    adjacency = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, piece = connected_components(adjacency, directed=False)
    return piece


def _sv_adjacency(voxel_sv, vedges, n_sv):
    a, b = voxel_sv[vedges[:, 0]], voxel_sv[vedges[:, 1]]
    cross = a != b
    lo, hi = np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])
    pair, contact = np.unique(lo * n_sv + hi, return_counts=True)
    return np.column_stack([pair // n_sv, pair % n_sv]), contact.astype(np.float64)


def _edge_convexity(centroid, normal, edges, params: SegmentationParams):
    """Per edge: normal angle (deg), convexity sign, and validity (LCCP sanity and step criteria)."""
    n1, n2 = normal[edges[:, 0]], normal[edges[:, 1]]
    d = centroid[edges[:, 0]] - centroid[edges[:, 1]]
    dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    d = d / dist[:, None]
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n1, n2), -1.0, 1.0)))
    sign = np.einsum("ij,ij->i", n1 - n2, d)  # > 0: convex (LCCP)
    # Sanity: the connection must cross the crease, not run along it (as it
    # does when two surfaces only touch through a gap or a step).
    s = np.cross(n1, n2)
    s_len = np.linalg.norm(s, axis=1)
    along = np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", d, s)) / np.maximum(s_len, 1e-12), 0, 1)))
    sanity_limit = params.sanity_deg / (1.0 + np.exp(-0.25 * (angle - 25.0)))
    sane = (s_len < 1e-6) | (along >= sanity_limit)
    mean_normal = _unit(n1 + n2)
    step = np.abs(np.einsum("ij,ij->i", d, mean_normal)) > params.smoothness
    return angle, sign, sane & ~step


# ---------------------------------------------------------------- segmentation
def _segment_graph(graph: SupervoxelGraph, params: SegmentationParams) -> np.ndarray:
    """Supervoxel -> segment (S,): LCCP components, concave cuts, then merge of tiny segments."""
    min_points = _min_points(graph, params)
    convex = graph.convex_with(params.concavity_tolerance_deg)
    labels = _components(graph.n_supervoxels, graph.edges[convex])
    labels = _merge_small(graph, labels, min_points)
    labels = _cut(graph, labels, convex, params, min_points)
    return _merge_small(graph, labels, min_points)


def _min_points(graph: SupervoxelGraph, params: SegmentationParams) -> float:
    if params.min_segment_points > 0:
        return float(params.min_segment_points)
    return 0.02 * float(graph.n_points.sum())


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    adjacency = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(adjacency, directed=False)[1]


def _compact(labels: np.ndarray) -> np.ndarray:
    return np.unique(labels, return_inverse=True)[1].ravel().astype(np.int64)


def _merge_small(graph: SupervoxelGraph, labels: np.ndarray, min_points: float) -> np.ndarray:
    """Merge each segment under ``min_points`` points into the neighbour it shares most contact with."""
    labels = _compact(labels)
    while True:
        size = np.bincount(labels, weights=graph.n_points)
        small = np.flatnonzero((size < min_points) & (size > 0))
        if len(small) == 0 or np.count_nonzero(size) < 2:
            return _compact(labels)
        victim = small[np.argmin(size[small])]
        a, b = labels[graph.edges[:, 0]], labels[graph.edges[:, 1]]
        touching = (a == victim) ^ (b == victim)
        if not touching.any():  # an island (a stray cluster)
            labels = _join_nearest(graph, labels, victim)
            continue
        other = np.where(a[touching] == victim, b[touching], a[touching])
        labels[labels == victim] = np.bincount(other, weights=graph.contact[touching]).argmax()


def _join_nearest(graph: SupervoxelGraph, labels: np.ndarray, victim: int) -> np.ndarray:
    """Labels with segment ``victim`` merged into the segment of the nearest other supervoxel."""
    members = np.flatnonzero(labels == victim)
    if len(members) < ISLAND_QUERY_MAX:
        # The k nearest supervoxels of each member, k one more than the members, include another.
        gap, near = graph.centroid_tree.query(graph.centroid_m[members], k=len(members) + 1)
        first = np.argmax(labels[near] != victim, axis=1)
        gap, near = gap[np.arange(len(members)), first], near[np.arange(len(members)), first]
    else:
        others = np.flatnonzero(labels != victim)
        gap, nearest = cKDTree(graph.centroid_m[others]).query(graph.centroid_m[members])
        near = others[nearest]
    labels = labels.copy()
    labels[members] = labels[near[np.argmin(gap)]]
    return _compact(labels)


def _cut(graph: SupervoxelGraph, labels: np.ndarray, convex: np.ndarray,
         params: SegmentationParams, min_points: float) -> np.ndarray:
    """Bisect segments along their Fiedler ordering where the cut is mostly concave (CPC's role)."""
    labels = labels.copy()
    queue = list(np.unique(labels))
    cuts = 0
    while queue and cuts < params.max_cuts:
        label = queue.pop(0)
        members = np.flatnonzero(labels == label)
        if graph.n_points[members].sum() < 2 * min_points or len(members) < 4:
            continue
        side = _best_cut(graph, members, convex, params, min_points)
        if side is None:
            continue
        new = labels.max() + 1
        labels[members[side]] = new
        cuts += 1
        before = labels.max()
        labels = _connected_pieces(graph, labels)
        queue += [label, new] + list(range(before + 1, labels.max() + 1))
    return labels


def _connected_pieces(graph: SupervoxelGraph, labels: np.ndarray) -> np.ndarray:
    """Labels split so each segment is connected; the largest piece of a segment keeps its label."""
    same = labels[graph.edges[:, 0]] == labels[graph.edges[:, 1]]
    piece = _components(graph.n_supervoxels, graph.edges[same])
    out = labels.copy()
    next_label = labels.max() + 1
    for label in np.unique(labels):  # a loop over segments
        pieces = piece[labels == label]
        kinds, counts = np.unique(pieces, return_counts=True)
        for extra in kinds[np.argsort(-counts)][1:]:
            out[piece == extra] = next_label
            next_label += 1
    return out


def _fiedler(e: np.ndarray, weight: np.ndarray, n: int) -> np.ndarray | None:
    """The Fiedler vector of the random-walk Laplacian of a weighted graph (None if disconnected)."""
    w = sparse.csr_matrix((np.r_[weight, weight], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                          shape=(n, n))
    degree = np.asarray(w.sum(axis=1)).ravel()
    if np.any(degree <= 0) or connected_components(w, directed=False)[0] > 1:
        return None
    scale = 1.0 / np.sqrt(degree)
    if n <= 400:
        sym = np.eye(n) - scale[:, None] * w.toarray() * scale[None, :]
        return np.linalg.eigh(sym)[1][:, 1] * scale
    sym = sparse.identity(n, format="csc") - sparse.diags(scale) @ w @ sparse.diags(scale)
    # Shift-invert just below 0 finds the smallest eigenpairs in a few sparse solves.
    start = np.random.default_rng(0).random(n)  # ARPACK's own random start would vary run to run
    values, vectors = eigsh(sym.tocsc(), k=2, sigma=-1e-3, which="LM", v0=start)
    return vectors[:, np.argsort(values)[1]] * scale


def _best_cut(graph, members, convex, params: SegmentationParams, min_points: float):
    """Boolean mask over ``members`` of one side of the best concave cut, or None."""
    local = -np.ones(graph.n_supervoxels, dtype=np.int64)
    local[members] = np.arange(len(members))
    e_local = local[graph.edges]
    inside = (e_local >= 0).all(axis=1)
    e = e_local[inside]
    if len(e) == 0:
        return None
    n = len(members)
    piece = _components(n, e)
    if piece.max() > 0:
        # A segment in pieces (stray supervoxels of noise points off the surface, joined to it
        # as islands) has no Fiedler vector: cut its largest piece. The islands take the side of
        # their nearest supervoxel there for now; _cut splits them off again and the final
        # merge of small segments gives them to a neighbour.
        main = piece == np.bincount(piece, weights=graph.n_points[members]).argmax()
        main_side = _best_cut(graph, members[main], convex, params, min_points)
        if main_side is None:
            return None
        _, nearest = cKDTree(graph.centroid_m[members[main]]).query(graph.centroid_m[members[~main]])
        side = np.empty(n, dtype=bool)
        side[main], side[~main] = main_side, main_side[nearest]
        return side
    concave = ~convex[inside]
    # Concave edges weigh little: the Fiedler vector then changes fast across them.
    weight = graph.contact[inside] * np.where(concave, 0.02, 1.0)
    fiedler = _fiedler(e, weight, n)
    if fiedler is None:
        return None
    order = np.argsort(fiedler)
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    # For each sweep position k (first k supervoxels on one side), the edges crossing it.
    lo, hi = np.minimum(rank[e[:, 0]], rank[e[:, 1]]), np.maximum(rank[e[:, 0]], rank[e[:, 1]])
    contact = graph.contact[inside]

    def crossing(values):
        delta = np.zeros(n + 1)
        np.add.at(delta, lo + 1, values)
        np.add.at(delta, hi + 1, -values)
        return np.cumsum(delta)[:n]

    cut_all = crossing(contact)
    cut_concave = crossing(contact * concave)
    size = np.r_[0.0, np.cumsum(graph.n_points[members][order])][:n]  # points in the first k
    total = float(graph.n_points[members].sum())
    score = np.where(cut_all > 0, cut_concave / np.maximum(cut_all, 1e-12), 0.0)
    ok = (size >= min_points) & (total - size >= min_points)
    ok[0] = False
    if not ok.any():
        return None
    k = int(np.flatnonzero(ok)[np.argmax(score[ok])])
    if score[k] < params.min_cut_score:
        return None
    side = np.zeros(n, dtype=bool)
    side[order[:k]] = True
    return side


# ---------------------------------------------------------------- auto
def _auto_labels(graph: SupervoxelGraph, params: SegmentationParams,
                 cache: dict[bytes, float] | None = None) -> tuple[np.ndarray, bool]:
    """The best of the candidate segmentations at several tolerances (and, on a noisy cloud, min cut
    scores), each merged down to 1..4 parts,
    or, when one part scores best, of that and a cut at the width profile's knee; and whether its
    borders lie at creases (not the knee's cut).

    Score (lower is better): the size-weighted misfit of one superquadric per
    part (see :func:`_part_misfit`), plus a fixed cost per extra part. A
    tool's parts (a handle, a head, a blade) are each close to a superquadric
    while their union is not, so the misfit drops sharply when a true part
    boundary is cut and barely when a part is split; the part cost keeps the
    latter from winning. On a noisy cloud the cuts also run at lower min cut
    scores, as the denoising leaves fewer edges of a crease concave.
    """
    weaker = [score for score in AUTO_NOISY_CUT_SCORES if score < params.min_cut_score] if graph.noisy else []
    cut_scores = {params.min_cut_score, *weaker}
    candidates: dict[bytes, np.ndarray] = {}
    for tolerance in sorted({params.concavity_tolerance_deg, *AUTO_TOLERANCES_DEG}):
        for cut_score in sorted(cut_scores):
            tuned = replace(params, concavity_tolerance_deg=tolerance, min_cut_score=cut_score)
            labels = _segment_graph(graph, tuned)
            for state in _merge_down(graph, labels, tuned):
                candidates.setdefault(_canonical(state).tobytes(), state)
    cache = {} if cache is None else cache  # part misfits, by the part's sample mask
    scores = {key: _auto_score(graph, labels, cache, params.part_cost) for key, labels in candidates.items()}
    best = candidates[min(scores, key=scores.get)]
    if best.max() == 0:
        # No concave cut pays off: try the shoulder of the width profile, where a convex
        # crease (a pencil's sharpened tip, a table knife's blade) may part the tool.
        knee = _profile_cut(graph)
        if knee is not None and _auto_score(graph, knee, cache, params.part_cost) < min(scores.values()):
            return knee, False
    return best, True


def _profile_cut(graph: SupervoxelGraph) -> np.ndarray | None:
    """Two parts split across the long axis where the tool's width profile bends most, or None.

    The profile is the 90th-percentile half-width along the 2nd and 3rd
    principal axes in bins along the 1st; the cut is the breakpoint of the
    best two-line fit to it. Only for elongated tools (length > 2.5 widths).
    """
    points = graph.sample_m
    centred = points - points.mean(axis=0)
    axes = np.linalg.eigh(centred.T @ centred)[1][:, ::-1]
    local = centred @ axes
    span = np.percentile(local, 99, axis=0) - np.percentile(local, 1, axis=0)
    if span[0] < PROFILE_ELONGATION * span[1]:
        return None
    edges = np.linspace(local[:, 0].min(), local[:, 0].max(), PROFILE_BINS + 1)
    bin_of = np.clip(np.searchsorted(edges, local[:, 0]) - 1, 0, PROFILE_BINS - 1)
    profile = np.zeros((PROFILE_BINS, 2))
    for b in range(PROFILE_BINS):  # a loop over bins
        inside = np.abs(local[bin_of == b, 1:])
        profile[b] = np.percentile(inside, 90, axis=0) if len(inside) >= 3 else np.nan
    valid = ~np.isnan(profile).any(axis=1)
    x = np.arange(PROFILE_BINS)[valid]
    y = profile[valid] / max(span[1], 1e-9)
    if len(x) < 12:
        return None
    best, best_error = None, np.inf
    for k in range(PROFILE_MIN_BINS, len(x) - PROFILE_MIN_BINS):  # a loop over breakpoints
        error = sum(np.polyfit(x[side], y[side], 1, full=True)[1].sum() for side in (slice(0, k), slice(k, None)))
        if error < best_error:
            best, best_error = k, error
    if best is None:
        return None
    cut = edges[x[best]]
    along = (graph.centroid_m - points.mean(axis=0)) @ axes[:, 0]
    return (along >= cut).astype(np.int64)


def _canonical(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered by first appearance, so equal partitions compare equal."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))
    return rank[inverse.ravel()].astype(np.int64)


def _merge_down(graph: SupervoxelGraph, labels: np.ndarray, params: SegmentationParams) -> list[np.ndarray]:
    """Merge the adjacent pair with the least concave border until one segment; states of <= 4 segments."""
    convex = graph.convex_with(params.concavity_tolerance_deg)
    labels = _compact(labels)
    states = []
    while True:
        k = int(labels.max()) + 1
        if k <= AUTO_MAX_SEGMENTS:
            states.append(labels.copy())
        if k == 1:
            return states
        a, b = labels[graph.edges[:, 0]], labels[graph.edges[:, 1]]
        cross = a != b
        if not cross.any():  # disconnected islands: join the smallest to the nearest segment
            size = np.bincount(labels, weights=graph.n_points)
            labels = _join_nearest(graph, labels, int(np.argmin(size)))
            continue
        pair = np.minimum(a, b)[cross] * k + np.maximum(a, b)[cross]
        keys, inverse = np.unique(pair, return_inverse=True)
        contact = np.bincount(inverse, weights=graph.contact[cross])
        concave = np.bincount(inverse, weights=graph.contact[cross] * ~convex[cross])
        best = keys[np.lexsort((-contact, concave / contact))[0]]
        labels[labels == best % k] = best // k
        labels = _compact(labels)


def _auto_score(graph: SupervoxelGraph, labels: np.ndarray, cache: dict[bytes, float],
                part_cost: float | None = None) -> float:
    sample_labels = labels[graph.sample_sv]
    total = len(sample_labels)
    if part_cost is None:
        part_cost = AUTO_NOISY_PART_PENALTY if graph.noisy else AUTO_PART_PENALTY
    score = part_cost * labels.max()
    for label in np.unique(sample_labels):
        mask = sample_labels == label
        key = np.packbits(mask).tobytes()
        if key not in cache:
            cache[key] = _part_misfit(graph.sample_m[mask], graph)
        score += cache[key] * mask.sum() / total
    return score


def _misfit_clip_m(graph: SupervoxelGraph) -> float:
    """Misfit saturates here, m: 2% of the tool's length, or 4 noise sigmas, so noise does not swamp it."""
    return max(AUTO_MISFIT_SHARE * graph.longest_m, AUTO_NOISE_CLIP * graph.noise_m)


def _fit_part(points: np.ndarray, subset_seed: int = 1) -> tuple[Superquadric, np.ndarray] | None:
    """A tapered superquadric fitted to at most ``AUTO_FIT_POINTS`` of a part's points (m), and those
    points; None for a part of under 30 points or a degenerate (flat or collinear) one."""
    from affordance_core.fitting import fit_superquadric_report

    if len(points) < 30:
        return None
    if len(points) > AUTO_FIT_POINTS:
        points = points[np.random.default_rng(subset_seed).choice(len(points), AUTO_FIT_POINTS, replace=False)]
    try:
        return fit_superquadric_report(points, taper=True, seed=0).superquadric, points
    except ToolInputError:
        return None


def _part_misfit(points: np.ndarray, graph: SupervoxelGraph) -> float:
    """How far a part's points (m) lie from a superquadric fitted to them, clipped at
    :func:`_misfit_clip_m`; 0 for a part too small to fit or one the fitter refuses.

    Clean cloud: the mean radial distance over the clip (0..1). Noisy cloud:
    the mean squared closest-point distance over (2% of the tool's length)
    squared, for the better of ``NOISY_FIT_TRIES`` fits to different subsets,
    each judged on all of the points (the clip may exceed 2%, so this can
    exceed 1). The radial distance multiplies noise by the obliquity of the
    ray from the part's centre (on a noisy pencil's rod, many times over), so
    splitting any long noisy part would look like a gain; noise of variance
    s^2 adds s^2 to a squared distance whatever the partition, so savings in
    it are the shape's alone.
    """
    clip = _misfit_clip_m(graph)
    if not graph.noisy:
        fitted = _fit_part(points)
        if fitted is None:
            return 0.0
        sq, points = fitted
        distance = np.abs(sq.radial_distance(points))
        return float(np.mean(np.minimum(np.nan_to_num(distance, nan=clip, posinf=clip), clip)) / clip)
    spacing = SURFACE_SPACING_VOXELS * graph.voxel_m
    best = _best_fit(points, lambda sq: float(np.mean(np.minimum(_surface_distance(sq, points, spacing), clip) ** 2)))
    return best[0] / (AUTO_MISFIT_SHARE * graph.longest_m) ** 2 if best else 0.0


def _best_fit(points: np.ndarray, misfit) -> tuple[float, Superquadric] | None:
    """Of ``NOISY_FIT_TRIES`` fits to different subsets of a noisy part's points (m), the one of
    least ``misfit(sq)``, with that misfit; None where none fits (see :func:`_fit_part`)."""
    tries = []
    for seed in range(NOISY_FIT_TRIES if len(points) > AUTO_FIT_POINTS else 1):  # else each try fits all points
        fitted = _fit_part(points, subset_seed=seed + 1)
        if fitted is not None:
            tries.append((misfit(fitted[0]), seed, fitted[0]))
    if not tries:
        return None
    least, _, sq = min(tries)
    return least, sq


def _surface_distance(sq: Superquadric, points: np.ndarray, spacing_m: float,
                      buried: Sequence[Superquadric] = ()) -> np.ndarray:
    """Distances (N,), m, of the points to the superquadric's surface sampled every ``spacing_m``
    (at most ``SURFACE_MAX_SAMPLES`` samples), leaving out where it lies inside any of ``buried``
    (unless that is all of it)."""
    n = int(np.clip(sq.surface_area_m2 / spacing_m ** 2, 100, SURFACE_MAX_SAMPLES))
    surface = sq.sample_surface(n, seed=0)
    hidden = np.zeros(len(surface), dtype=bool)
    for other in buried:  # a loop over parts
        hidden |= other.contains(surface)
    if hidden.all():  # a part swallowed by another: all of its surface
        hidden[:] = False
    return cKDTree(surface[~hidden]).query(points)[0]


# ---------------------------------------------------------------- noisy clouds
def _refined(points: np.ndarray, labels: np.ndarray, voxel_m: float) -> np.ndarray:
    """Point labels (N,) of the points (m) with the part borders moved to where the parts'
    superquadrics meet.

    Under noise the denoising rounds creases over its reach and supervoxels
    place borders to half a seed (~1 cm on a hammer at 1% noise); the parts'
    fits place them to the noise: each pass fits a superquadric per part and
    gives each point to the part whose visible surface lies nearest.
    """
    labels = _compact(labels)
    for _ in range(REFINE_PASSES):
        nearest = np.argmin(_part_distances(points, labels, voxel_m), axis=1)
        if np.array_equal(nearest, labels):
            break
        labels = _compact(nearest)
    return labels


def _first_order_distance(sq: Superquadric, points: np.ndarray) -> np.ndarray:
    """Distances (N,), m, of points near a superquadric to its surface: the radial distance times
    the cosine between the ray and the normal (at least 0.1, as the ray runs along a thin part)."""
    ray = _unit(points - sq.translation)
    cosine = np.abs(np.einsum("ij,ij->i", ray, sq.surface_normals(points)))
    return np.abs(np.nan_to_num(sq.radial_distance(points), nan=np.inf)) * np.maximum(cosine, 0.1)


def _part_distances(points: np.ndarray, labels: np.ndarray, voxel_m: float) -> np.ndarray:
    """Distances (N, k), m, of the points to each part's fitted superquadric where it lies outside the
    others (the visible surface), sampled every half voxel.

    A flat or collinear part (no fit) keeps its points and takes no others; one
    of under 30 points, too few to fit, hands them to the nearest other part.
    """
    fits: list[Superquadric | None] = []
    for part in range(int(labels.max()) + 1):  # a loop over parts
        member = points[labels == part]
        best = _best_fit(member, lambda sq: float(np.median(_first_order_distance(sq, member))))
        fits.append(best[1] if best else None)
    distance = np.empty((len(points), len(fits)))
    for part, sq in enumerate(fits):  # a loop over parts
        if sq is None:
            kept = np.count_nonzero(labels == part) >= 30
            distance[:, part] = np.where((labels == part) & kept, 0.0, np.inf)
            continue
        others = [other for other in fits if other is not None and other is not sq]
        distance[:, part] = _surface_distance(sq, points, SURFACE_SPACING_VOXELS * voxel_m, others)
    return distance


def _check(params: SegmentationParams, cloud: ToolCloud) -> None:
    where = cloud.source or cloud.name
    for name in ("voxel_m", "seed_m"):
        if not getattr(params, name) > 0:
            raise ToolInputError(where, f"{name} must be positive, got {getattr(params, name)}")
    if params.seed_m < params.voxel_m:
        raise ToolInputError(where, f"seed_m ({params.seed_m}) must be at least voxel_m ({params.voxel_m})")
    if params.max_cuts < 0:
        raise ToolInputError(where, f"max_cuts must be non-negative, got {params.max_cuts}")
    if params.part_cost is not None and not params.part_cost >= 0:
        raise ToolInputError(where, f"part_cost must be non-negative, got {params.part_cost}")

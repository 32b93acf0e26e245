"""Cloud preparation: the principal frame, rescale, centre, voxel downsample, outlier removal, normals,
the sampling spacing. (Scans as they come are taken in by ``intake.prepare_scan``.)

All functions are pure: they take a ``ToolCloud`` and return a new one.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError

THESIS_MIN_LONGEST_M = 0.25
THESIS_MAX_LONGEST_M = 0.40
ORIENT_MAX_CELLS = 1 << 25
"""Cells of the flood-fill grid of :func:`orient_normals_outward` at most (~9 bytes each at the peak,
so ~300 MB): past it the voxels grow, as they already do past 384 along the longest side."""
PROBE_CHUNK = 20_000  # points marched outward at a time (80 steps x 3 coordinates each)


def principal_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points' own frame: their centroid (3,), m, and a rotation (3, 3) whose columns are their
    principal axes by descending spread, each turned towards the side the points reach farther (the
    sign of the third moment), right-handed.

    Points in it, ``(points - centre) @ rotation``, are the same whatever rigid motion the input
    had, so work done there (segmentation's voxel grid, a fit's starts) does not depend on the pose.
    """
    points = np.asarray(points, dtype=float)
    centre = points.mean(axis=0)
    offsets = points - centre
    _, vectors = np.linalg.eigh(offsets.T @ offsets)
    axes = vectors[:, ::-1]
    skew = np.sum((offsets @ axes) ** 3, axis=0)
    axes = axes * np.where(skew < 0.0, -1.0, 1.0)
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    return centre, axes


def in_principal_frame(cloud: ToolCloud) -> tuple[ToolCloud, np.ndarray, np.ndarray]:
    """The cloud moved into its :func:`principal_frame` (points and normals; labels kept), with the
    frame's centre and rotation: ``x -> rotation @ x + centre`` moves it back."""
    centre, axes = principal_frame(cloud.points)
    # Rounded to the nanometre: a turned input leaves differences in the last bits, and downstream
    # choices on a knife edge (a voxel size from the spacing, a point on a cell wall) must not see them.
    own = cloud.replace(points=np.round((cloud.points - centre) @ axes, 9),
                        normals=None if cloud.normals is None else cloud.normals @ axes)
    return own, centre, axes


def longest_dimension_m(cloud: ToolCloud) -> float:
    """Longest side of the axis-aligned bounding box, m."""
    return float(cloud.extent_m.max())


def rescale_thesis(cloud: ToolCloud) -> ToolCloud:
    """Scale by powers of ten until the longest dimension lies in [0.25, 0.40] m (thesis Algorithm 1).

    Meant for web models whose units are unknown (mm, cm, inches as tenths...).
    A cloud whose size can't be brought into the window by powers of ten is
    scaled until it first passes inside or just below it, as in the thesis.
    """
    longest = longest_dimension_m(cloud)
    if longest <= 0:
        raise ToolInputError(cloud.source or cloud.name, "all points coincide; the cloud has no size")
    factor = 1.0
    while longest * factor < THESIS_MIN_LONGEST_M:
        factor *= 10.0
    while longest * factor > THESIS_MAX_LONGEST_M:
        factor /= 10.0
    return cloud.replace(points=cloud.points * factor)


def rescale_to_longest(cloud: ToolCloud, longest_m: float) -> ToolCloud:
    """Scale uniformly about the centroid so the longest bounding-box side is ``longest_m``."""
    if not longest_m > 0:
        raise ToolInputError(cloud.source or cloud.name, f"target size must be positive, got {longest_m}")
    longest = longest_dimension_m(cloud)
    if longest <= 0:
        raise ToolInputError(cloud.source or cloud.name, "all points coincide; the cloud has no size")
    centre = cloud.points.mean(axis=0)
    return cloud.replace(points=centre + (cloud.points - centre) * (longest_m / longest))


def center(cloud: ToolCloud) -> ToolCloud:
    """Translate so the centroid of the points is at the origin."""
    return cloud.replace(points=cloud.points - cloud.points.mean(axis=0))


def voxel_downsample(cloud: ToolCloud, voxel_m: float) -> ToolCloud:
    """One point per occupied voxel of side ``voxel_m`` (m): the mean of its points.

    Normals are averaged and renormalised; a voxel's label is the most common
    label among its points.
    """
    if not voxel_m > 0:
        raise ToolInputError(cloud.source or cloud.name, f"voxel size must be positive, got {voxel_m}")
    keys = np.floor((cloud.points - cloud.points.min(axis=0)) / voxel_m).astype(np.int64)
    _, voxel, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    voxel = voxel.ravel()
    n_voxels = len(counts)
    points = np.column_stack([np.bincount(voxel, weights=cloud.points[:, i], minlength=n_voxels)
                              for i in range(3)]) / counts[:, None]
    normals = None
    if cloud.normals is not None:
        summed = np.column_stack([np.bincount(voxel, weights=cloud.normals[:, i], minlength=n_voxels)
                                  for i in range(3)])
        first = cloud.normals[np.unique(voxel, return_index=True)[1]]
        length = np.linalg.norm(summed, axis=1, keepdims=True)
        # Opposite normals (both faces of a thin wall in one voxel) cancel; keep one of them.
        normals = np.where(length > 1e-6, summed / np.maximum(length, 1e-12), first)
    labels = None if cloud.labels is None else _majority(voxel, cloud.labels, n_voxels)
    return cloud.replace(points=points, normals=normals, labels=labels)


def _majority(group: np.ndarray, labels: np.ndarray, n_groups: int) -> np.ndarray:
    pairs, pair_counts = np.unique(np.column_stack([group, labels]), axis=0, return_counts=True)
    # Sort by group, then by count descending; the first row of each group wins.
    order = np.lexsort((-pair_counts, pairs[:, 0]))
    pairs = pairs[order]
    first = np.r_[True, pairs[1:, 0] != pairs[:-1, 0]]
    result = np.empty(n_groups, dtype=np.int64)
    result[pairs[first, 0]] = pairs[first, 1]
    return result


def remove_statistical_outliers(cloud: ToolCloud, k: int = 20, std_ratio: float = 2.0) -> ToolCloud:
    """Drop points whose mean distance to their ``k`` nearest neighbours exceeds mean + std_ratio * std."""
    if len(cloud) <= k:
        return cloud
    distances, _ = cKDTree(cloud.points).query(cloud.points, k=k + 1)
    mean_distance = distances[:, 1:].mean(axis=1)
    keep = mean_distance <= mean_distance.mean() + std_ratio * mean_distance.std()
    return cloud.select(keep)


def estimate_normals(cloud: ToolCloud, k: int = 24, orient: bool = True) -> ToolCloud:
    """Normals from the smallest principal axis of each point's ``k`` neighbours, oriented outward."""
    if len(cloud) < 3:
        raise ToolInputError(cloud.source or cloud.name, f"too few points ({len(cloud)}) to estimate normals")
    k = min(k, len(cloud))
    _, neighbours = cKDTree(cloud.points).query(cloud.points, k=k)
    patch = cloud.points[neighbours]
    patch = patch - patch.mean(axis=1, keepdims=True)
    covariance = np.einsum("nki,nkj->nij", patch, patch)
    _, vectors = np.linalg.eigh(covariance)
    normals = vectors[:, :, 0]
    if orient:
        normals = orient_normals_outward(cloud.points, normals)
    return cloud.replace(normals=normals, normals_from_faces=False)


def orient_normals_outward(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Flip normals (N, 3) to point out of the solid the points (N, 3) bound.

    The cloud is voxelised and the empty space connected to the grid border is
    flood-filled as "outside". From each point we march along +n and -n: the
    side that reaches outside sooner is outward (through a solid part one side
    must cross its whole thickness). Where the two tie (a wall thinner than a
    voxel, an open scan) the point is oriented away from the centroid of its
    neighbourhood, which lies inside a curved or two-sided thin surface.
    """
    points = np.asarray(points, dtype=float)
    normals = np.asarray(normals, dtype=float)
    tree = cKDTree(points)
    # The 6th-neighbour distance is a sampling-density scale that ignores the
    # close pairs of an uneven sampling; two dilations close the shell.
    voxel = max(float(np.median(tree.query(points, k=min(7, len(points)))[0][:, -1])), 1e-9)
    extent = points.max(axis=0) - points.min(axis=0)
    voxel = max(voxel, float(extent.max()) / 384.0)  # bounds the grid for dense scans
    dilations, margin = 2, 4
    # ... and for bulky ones: at most ORIENT_MAX_CELLS cells, whatever the bounding box's shape.
    while float(np.prod(np.ceil(extent / voxel) + 2 * margin + 1)) > ORIENT_MAX_CELLS:
        voxel *= 1.05
    origin = points.min(axis=0) - margin * voxel
    shape = np.ceil(extent / voxel).astype(int) + 2 * margin + 1
    occupied = np.zeros(shape, dtype=bool)
    occupied[tuple(np.floor((points - origin) / voxel).astype(int).T)] = True
    occupied = ndimage.binary_dilation(occupied, iterations=dilations)
    empty_regions, _ = ndimage.label(~occupied)
    outside = empty_regions == empty_regions[0, 0, 0]

    # Half-voxel steps out to 40 voxels: far enough to cross any tool wall.
    steps = np.arange(1, 81) * (0.5 * voxel)

    def first_outside(direction: np.ndarray) -> np.ndarray:
        found = np.empty(len(points), dtype=np.int64)
        for start in range(0, len(points), PROBE_CHUNK):  # chunks bound the probes' memory
            part = slice(start, start + PROBE_CHUNK)
            probe = points[part, None, :] + steps[None, :, None] * direction[part, None, :]
            cell = np.floor((probe - origin) / voxel).astype(int)
            cell = np.clip(cell, 0, shape - 1)
            hit = outside[cell[..., 0], cell[..., 1], cell[..., 2]]
            found[part] = np.where(hit.any(axis=1), hit.argmax(axis=1), len(steps))
        return found

    forward, backward = first_outside(normals), first_outside(-normals)
    sign = np.sign(backward - forward).astype(float)
    tie = sign == 0
    if tie.any():
        _, neighbours = tree.query(points[tie], k=min(48, len(points)))
        local_centre = points[neighbours].mean(axis=1)
        dot = np.einsum("ij,ij->i", normals[tie], points[tie] - local_centre)
        sign[tie] = np.where(dot >= 0, 1.0, -1.0)
    return normals * sign[:, None]


def prepare(
    cloud: ToolCloud,
    *,
    rescale: str | float | None = None,
    voxel_m: float | None = None,
    outliers: bool = False,
    normals: bool = True,
    centre: bool = True,
) -> ToolCloud:
    """The usual chain: rescale ("thesis", a target longest side in m, or None), centre,
    downsample, remove outliers, estimate oriented normals (when the cloud has none)."""
    if rescale == "thesis":
        cloud = rescale_thesis(cloud)
    elif rescale is not None:
        cloud = rescale_to_longest(cloud, float(rescale))
    if centre:
        cloud = center(cloud)
    if voxel_m:
        cloud = voxel_downsample(cloud, voxel_m)
    if outliers:
        cloud = remove_statistical_outliers(cloud)
    if normals and cloud.normals is None:
        cloud = estimate_normals(cloud)
    return cloud


def point_spacing_m(points: np.ndarray, neighbour: int = 3, tree: cKDTree | None = None) -> float:
    """Median distance from a point to its ``neighbour``-th nearest other point (a seeded sample of 2,000
    points), in the points' unit; 0 for too few points. ``tree``: a KD-tree of ``points`` already built."""
    if len(points) <= neighbour:
        return 0.0
    sample = points[np.random.default_rng(0).choice(len(points), size=min(2000, len(points)), replace=False)]
    return float(np.median((tree or cKDTree(points)).query(sample, k=neighbour + 1)[0][:, -1]))

"""The volume a scanned surface encloses, from its points alone.

A scan samples a tool's surface: both faces of a spoon's bowl or a pan's
wall, the whole skin of a handle. The points are binned into cubic voxels of
``VOXEL_M``; gaps up to twice the sampling spacing are closed (they lie
between samples, not in the object); cavities the surface closes off are
filled; every voxel the surface or its inside occupies counts whole. A solid
part then weighs what it encloses, and a wall is taken as at least one voxel
thick: a scan does not resolve a 1 mm sheet's two faces, and a fitted solid
superquadric would weigh the whole space the wall surrounds.

``VOXEL_M`` and ``BOUNDARY_WEIGHT`` (the share of a boundary voxel counted)
were chosen by leave-one-family-out cross-validation on ToolWeb's measured
masses of metal tools, ``benchmarks/mass.py`` (docs/benchmarks.md): every
held-out family chose 1.25 mm and whole voxels.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from affordance_core.preprocess import principal_frame

VOXEL_M = 0.00125
"""Voxel edge, m: the thinnest wall a scan is taken to have (cross-validated; see the module docstring)."""
BOUNDARY_WEIGHT = 1.0
"""Share of each boundary voxel's volume counted (cross-validated against 0.5, a surface through its middle)."""
MAX_VOXELS = 40_000_000
"""Grid size above which the voxel edge grows, so memory stays bounded (tens of MB)."""
GAP_SPACINGS = 2.0
"""Gaps up to this many sampling spacings are closed as gaps between samples."""
_SPACING_SAMPLE = 2000
_FACES = ndimage.generate_binary_structure(3, 1)


def sampling_spacing_m(points: np.ndarray) -> float:
    """Median distance from a point to its nearest neighbour, m (over up to 2,000 points)."""
    sample = points[:: max(1, len(points) // _SPACING_SAMPLE)]
    distance, _ = cKDTree(points).query(sample, k=2)
    return float(np.median(distance[:, 1]))


def enclosed_volume_m3(points: np.ndarray, voxel_m: float = VOXEL_M,
                       boundary_weight: float = BOUNDARY_WEIGHT) -> float:
    """Volume enclosed by the surface the points sample, m^3 (see the module docstring).

    points: (N, 3) surface samples, m, voxelised in their principal frame. The voxel edge grows past ``voxel_m``
    where the tool's bounding box would need more than ``MAX_VOXELS``.
    """
    points = np.asarray(points, dtype=float)
    if len(points) < 4:
        return 0.0
    centre, axes = principal_frame(points)
    points = (points - centre) @ axes  # the tool's own frame: the same grid in any pose, and a tight one
    low = points.min(axis=0)
    extent = points.max(axis=0) - low
    voxel_m = max(voxel_m, float(np.prod(extent + voxel_m) / MAX_VOXELS) ** (1.0 / 3.0))
    close = max(1, int(np.ceil(GAP_SPACINGS * sampling_spacing_m(points) / voxel_m)))
    pad = close + 1
    index = np.floor((points - low) / voxel_m).astype(np.int64) + pad
    grid = np.zeros(tuple(index.max(axis=0) + pad + 1), dtype=bool)
    grid[tuple(index.T)] = True
    grid = ndimage.binary_closing(grid, structure=_FACES, iterations=close)
    solid = _filled(grid)
    interior = ndimage.binary_erosion(solid, structure=_FACES)
    boundary = np.count_nonzero(solid) - np.count_nonzero(interior)
    return float((np.count_nonzero(interior) + boundary_weight * boundary) * voxel_m**3)


def _filled(grid: np.ndarray) -> np.ndarray:
    """The grid with every empty region that does not reach its border filled (one labelling pass,
    where ``ndimage.binary_fill_holes`` propagates voxel by voxel)."""
    empty, _ = ndimage.label(~grid, structure=_FACES)
    border = np.unique(np.concatenate([empty[[0, -1]].ravel(), empty[:, [0, -1]].ravel(),
                                       empty[:, :, [0, -1]].ravel()]))
    return ~np.isin(empty, border[border > 0])

"""Segmentation parameters: the grid, the supervoxels, LCCP's convexity and the cuts; lengths in m, angles in deg."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError
from affordance_core.preprocess import point_spacing_m

# Default grid, from the tool's size and sampling (see SegmentationParams).
VOXELS_PER_LENGTH = 160.0
VOXEL_RANGE_M = (0.0008, 0.003)
SEED_VOXELS = 4.0
SPACING_VOXELS = 1.2
NOISE_VOXELS = 1.5  # voxels at least this many noise sigmas wide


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

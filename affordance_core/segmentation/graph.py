"""Supervoxels (VCCS-like) and their adjacency graph, each edge's convexity by LCCP's criteria."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from affordance_core.cloud import ToolCloud
from affordance_core.segmentation.params import DEFAULT_PARAMS, SegmentationParams
from affordance_core.segmentation.voxels import (_estimated_normals, _group_sum, _orient, _unit, _voxel_adjacency,
                                                 _voxel_normals, _voxelise)

AUTO_SAMPLE_POINTS = 4000  # points standing for the cloud when fitting parts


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

"""Noisy clouds: part borders re-placed point by point to where the parts' fitted superquadrics meet."""

from __future__ import annotations

import numpy as np

from affordance_core.segmentation.auto import SURFACE_SPACING_VOXELS, _best_fit, _surface_distance
from affordance_core.segmentation.cuts import _compact
from affordance_core.segmentation.voxels import _unit
from affordance_core.superquadric import Superquadric

# noisy clouds: borders re-placed by superquadric fits
REFINE_PASSES = 3  # fit, reassign; a border blurred by 1 cm settles within 2-3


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

"""Noise: whether a cloud's neighbourhoods are blobs rather than surfaces, and flattening it back onto one."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

# Noise: clean sampled surfaces score < 0.01; noise of 0.2% of the size ~0.03, of 1% 0.05-0.15.
NOISY_VARIATION = 0.02
DENOISE_NEIGHBOURS = 48
DENOISE_PASSES = 5
# A noisy cloud is flattened and judged for noise once its noise (as estimated) reaches this share of the
# default voxel: clean ToolWeb scans that look noisy read 0.19-0.54 and keep the clean path (and its
# speed); under 0.5-1% noise they read 0.36-1.04, and below 2/3 (where voxels need no coarsening) the
# unflattened noisy normals split a pencil's rod or fuse a pan into one part.
FLATTEN_NOISE_VOXELS = 0.55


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

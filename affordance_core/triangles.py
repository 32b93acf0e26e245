"""Triangle arithmetic shared by mesh sampling and superquadric surfaces."""

from __future__ import annotations

import numpy as np


def triangle_areas(corners: np.ndarray) -> np.ndarray:
    """Areas (T,) of triangles given as corners (T, 3, 3), m^2."""
    return corner_areas(corners[:, 0], corners[:, 1], corners[:, 2])


def corner_areas(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Areas (...) of the triangles with corners a, b, c (..., 3), m^2."""
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=-1)


def uniform_in_triangles(corners: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One point per triangle, uniform over its area: corners (T, 3, D) -> points (T, D)."""
    n = len(corners)
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0  # fold the far half of the unit square back into the triangle
    u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
    return corners[:, 0] + u[:, None] * (corners[:, 1] - corners[:, 0]) + v[:, None] * (corners[:, 2] - corners[:, 0])

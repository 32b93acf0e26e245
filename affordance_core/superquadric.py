"""Superquadrics: the part primitive of every tool model.

A superquadric lives in its own part frame. Its canonical (undeformed) surface
is the superellipsoid (Barr 1981; Solina & Bajcsy 1990)::

    F(x, y, z) = ((|x|/a1)^(2/e2) + (|y|/a2)^(2/e2))^(e2/e1) + (|z|/a3)^(2/e1)

with F < 1 inside, F = 1 on the surface and F > 1 outside. Two optional
deformations follow, in this order:

1. linear tapering along z: ``X = (Kx z/a3 + 1) x``, ``Y = (Ky z/a3 + 1) y``;
2. circular bending of the z axis with curvature ``bend_k`` (1/m) in the
   plane at angle ``bend_alpha`` (rad) from x (Jaklic, Leonardis & Solina,
   "Segmentation and Recovery of Superquadrics", 2000, ch. 2).

Finally ``rotation`` (columns are the part axes in world coordinates) and
``translation`` (the part origin in world coordinates, m) place it.

Volume, centroid and inertia have closed forms in Beta functions for the
tapered shape; a bent shape uses its watertight mesh instead (bending
conserves volume only to first order in ``bend_k``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.polynomial import polynomial as P

from affordance_core.triangles import corner_areas, triangle_areas, uniform_in_triangles

E_MIN = 0.1
"""Smallest shape exponent accepted: e -> 0 is a degenerate box."""
E_MAX = 2.0
"""Largest shape exponent accepted: beyond 2 the shape is no longer convex."""
K_MAX = 1.0
"""Largest absolute tapering factor: beyond 1 the part pinches through zero width."""
SHAPE_FIELDS = ("a1", "a2", "a3", "e1", "e2", "kx", "ky")
"""Semi-axes (m), shape exponents and tapering: what the fitter finds, and the model vector's first seven."""
BEND_FIELDS = ("bend_k", "bend_alpha")
"""Bending curvature (1/m) and plane angle (rad): built-in parts only; the fitter does not bend."""

# The two triangles of each cell of a surface grid, as (eta, omega) index offsets of their corners.
_CELL_TRIANGLES = np.array([[(0, 0), (1, 0), (1, 1)], [(0, 0), (1, 1), (0, 1)]])
_LOG_F_MAX = 700.0  # exp(700) is near float64's limit; farther points are just "outside".


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of a solid of unit density.

    ``inertia_per_density_m5`` is the inertia tensor about the centroid in world
    axes per unit density (m^5); multiply by a density in kg/m^3 for kg*m^2.
    """

    volume_m3: float
    centroid_m: np.ndarray
    inertia_per_density_m5: np.ndarray

    def inertia_kg_m2(self, density_kg_m3: float) -> np.ndarray:
        """Inertia tensor (3, 3) about the centroid in world axes, kg*m^2."""
        return density_kg_m3 * self.inertia_per_density_m5


@dataclass(frozen=True, eq=False)
class Superquadric:
    """One superquadric: scale, shape, tapering, bending and pose.

    a1, a2, a3: semi-axes, m (> 0). e1, e2: shape exponents in [0.1, 2].
    kx, ky: tapering factors in [-1, 1]. bend_k: bending curvature, 1/m
    (0 = straight). bend_alpha: bending plane angle about z, rad.
    rotation: (3, 3) world-from-part rotation. translation: (3,) part origin, m.
    """

    a1: float
    a2: float
    a3: float
    e1: float = 1.0
    e2: float = 1.0
    kx: float = 0.0
    ky: float = 0.0
    bend_k: float = 0.0
    bend_alpha: float = 0.0
    rotation: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in SHAPE_FIELDS + BEND_FIELDS:
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise ValueError(f"superquadric {name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if min(self.a1, self.a2, self.a3) <= 0:
            raise ValueError(f"superquadric scale must be > 0, got {self.scale}")
        if not (E_MIN <= self.e1 <= E_MAX and E_MIN <= self.e2 <= E_MAX):
            raise ValueError(f"superquadric e1, e2 must lie in [{E_MIN}, {E_MAX}], got {self.e1}, {self.e2}")
        if max(abs(self.kx), abs(self.ky)) > K_MAX:
            raise ValueError(f"superquadric tapering must lie in [-1, 1], got {self.kx}, {self.ky}")
        if abs(self.bend_k) * max(self.a1, self.a2) >= 1.0:
            raise ValueError("superquadric bending radius must exceed the part's half-width")
        rotation = np.array(self.rotation, dtype=float).reshape(3, 3)
        if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ValueError("superquadric rotation must be a proper rotation matrix")
        translation = np.array(self.translation, dtype=float).reshape(3)
        if not np.all(np.isfinite(translation)):
            raise ValueError("superquadric translation must be finite")
        rotation.setflags(write=False)
        translation.setflags(write=False)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "translation", translation)

    # ------------------------------------------------------------------ basics
    @property
    def scale(self) -> np.ndarray:
        """Semi-axes (a1, a2, a3), m."""
        return np.array([self.a1, self.a2, self.a3])

    @property
    def is_bent(self) -> bool:
        return self.bend_k != 0.0

    def replace(self, **changes) -> "Superquadric":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def transformed(self, rotation: np.ndarray, translation: np.ndarray = (0.0, 0.0, 0.0)) -> "Superquadric":
        """This superquadric moved by the rigid motion ``x -> rotation @ x + translation``."""
        rotation = np.asarray(rotation, dtype=float)
        return self.replace(
            rotation=rotation @ self.rotation,
            translation=rotation @ self.translation + np.asarray(translation, dtype=float),
        )

    # ---------------------------------------------------------------- frames
    def world_to_part(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to the part frame (before undoing deformations)."""
        return (np.asarray(points, dtype=float) - self.translation) @ self.rotation

    def part_to_world(self, points: np.ndarray) -> np.ndarray:
        """Part-frame points (N, 3) to world coordinates."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def deform(self, canonical: np.ndarray) -> np.ndarray:
        """Canonical superellipsoid points (N, 3) to deformed part-frame points."""
        x, y, z = canonical.T
        t = z / self.a3
        x = (self.kx * t + 1.0) * x
        y = (self.ky * t + 1.0) * y
        if self.is_bent:
            k, alpha = self.bend_k, self.bend_alpha
            r = np.cos(alpha - np.arctan2(y, x)) * np.hypot(x, y)
            gamma = z * k
            big_r = 1.0 / k - np.cos(gamma) * (1.0 / k - r)
            x = x + np.cos(alpha) * (big_r - r)
            y = y + np.sin(alpha) * (big_r - r)
            z = np.sin(gamma) * (1.0 / k - r)
        return np.column_stack([x, y, z])

    def undeform(self, part_points: np.ndarray) -> np.ndarray:
        """Deformed part-frame points (N, 3) back to the canonical superellipsoid frame."""
        x, y, z = np.asarray(part_points, dtype=float).T
        if self.is_bent:
            k, alpha = self.bend_k, self.bend_alpha
            big_r = np.cos(alpha - np.arctan2(y, x)) * np.hypot(x, y)
            inv_k = 1.0 / k
            gamma = np.arctan2(z, inv_k - big_r) if k > 0 else np.arctan2(-z, big_r - inv_k)
            r = inv_k - np.sign(inv_k) * np.hypot(z, inv_k - big_r)
            x = x - np.cos(alpha) * (big_r - r)
            y = y - np.sin(alpha) * (big_r - r)
            z = gamma / k
        t = z / self.a3
        # Past the pinch point of a full taper the factor would flip sign; such
        # points are outside anyway, so a tiny positive factor keeps them there.
        x = x / np.maximum(self.kx * t + 1.0, 1e-9)
        y = y / np.maximum(self.ky * t + 1.0, 1e-9)
        return np.column_stack([x, y, z])

    # ------------------------------------------------------ inside-outside
    def _log_f_canonical(self, canonical: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            log_abs = np.log(np.abs(canonical) / self.scale)
        lx = (2.0 / self.e2) * log_abs[:, 0]
        ly = (2.0 / self.e2) * log_abs[:, 1]
        lz = (2.0 / self.e1) * log_abs[:, 2]
        return np.minimum(np.logaddexp((self.e2 / self.e1) * np.logaddexp(lx, ly), lz), _LOG_F_MAX)

    def log_inside_outside(self, points: np.ndarray) -> np.ndarray:
        """log F at world points (N, 3); -inf at the centre, computed without overflow."""
        return self._log_f_canonical(self.undeform(self.world_to_part(_as_points(points))))

    def inside_outside(self, points: np.ndarray) -> np.ndarray:
        """Inside-outside function F at world points (N, 3): < 1 inside, 1 on the surface."""
        return np.exp(self.log_inside_outside(points))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the world points (N, 3) inside the solid."""
        return self.log_inside_outside(points) < 0.0

    def radial_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed radial distance to the surface (m, > 0 outside), measured in the canonical frame.

        Distance along the ray from the part centre through each point (Whaite &
        Ferrie 1991): ``|r| (1 - F^(-e1/2))``. Exact for spheres; elsewhere it
        overstates the Euclidean distance by 1/cos of the angle between the ray
        and the surface normal (up to ~10x near the edges of thin, box-like
        parts). For tapered or bent parts it is measured before deformation.
        """
        canonical = self.undeform(self.world_to_part(_as_points(points)))
        log_f = self._log_f_canonical(canonical)
        radius = np.linalg.norm(canonical, axis=1)
        with np.errstate(over="ignore", invalid="ignore"):
            distance = radius * (1.0 - np.exp(-0.5 * self.e1 * log_f))
        return np.where(radius > 0.0, distance, -min(self.a1, self.a2, self.a3))

    def surface_normals(self, points: np.ndarray) -> np.ndarray:
        """Unit outward normals (N, 3) at world points on or near the surface (gradient of log F)."""
        points = _as_points(points)
        step = 1e-6 * float(np.max(self.scale))
        gradient = np.empty_like(points)
        for axis in range(3):  # three axes, not a loop over points
            offset = np.zeros(3)
            offset[axis] = step
            gradient[:, axis] = self.log_inside_outside(points + offset) - self.log_inside_outside(points - offset)
        norm = np.linalg.norm(gradient, axis=1, keepdims=True)
        return gradient / np.where(norm > 0, norm, 1.0)

    # ------------------------------------------------------------- surface
    def surface_points(self, eta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """World points on the surface at latitude ``eta`` in [-pi/2, pi/2] and longitude ``omega``."""
        ce, se = np.cos(eta), np.sin(eta)
        cw, sw = np.cos(omega), np.sin(omega)
        canonical = np.column_stack([
            self.a1 * _signed_pow(ce, self.e1) * _signed_pow(cw, self.e2),
            self.a2 * _signed_pow(ce, self.e1) * _signed_pow(sw, self.e2),
            self.a3 * _signed_pow(se, self.e1),
        ])
        return self.part_to_world(self.deform(canonical))

    def grid_angles(self, n_eta: int, n_omega: int) -> tuple[np.ndarray, np.ndarray]:
        # Equal steps in the polar angle of the surface point rather than in the
        # parameter keep vertices spread when e is small (Franklin & Barr 1981).
        theta_eta = np.linspace(-np.pi / 2, np.pi / 2, n_eta + 1)
        theta_omega = np.linspace(-np.pi, np.pi, n_omega + 1)
        return _angle_center_to_param(theta_eta, self.e1), _angle_center_to_param(theta_omega, self.e2)

    def mesh(self, n_eta: int = 48, n_omega: int = 96) -> tuple[np.ndarray, np.ndarray]:
        """Watertight triangle mesh: vertices (V, 3) in world m, faces (F, 3) outward-wound.

        ``n_eta`` latitude bands pole to pole, ``n_omega`` longitude sectors.
        """
        eta, omega = self.grid_angles(n_eta, n_omega)
        omega = omega[:-1]  # the seam column is shared, not duplicated
        ring_eta = np.repeat(eta[1:-1], n_omega)
        ring_omega = np.tile(omega, n_eta - 1)
        vertices = np.vstack([
            self.surface_points(np.array([-np.pi / 2]), np.array([0.0])),
            self.surface_points(ring_eta, ring_omega),
            self.surface_points(np.array([np.pi / 2]), np.array([0.0])),
        ])
        south, north = 0, len(vertices) - 1
        ring = np.arange(n_omega)
        nxt = (ring + 1) % n_omega

        def vid(band: int, col: np.ndarray) -> np.ndarray:
            return 1 + band * n_omega + col

        bands = np.arange(n_eta - 2)[:, None]
        lower_a, lower_b = vid(bands, ring), vid(bands, nxt)
        upper_a, upper_b = vid(bands + 1, ring), vid(bands + 1, nxt)
        faces = np.vstack([
            np.column_stack([np.full(n_omega, south), vid(0, nxt), vid(0, ring)]),
            np.stack([lower_a, lower_b, upper_b], axis=-1).reshape(-1, 3),
            np.stack([lower_a, upper_b, upper_a], axis=-1).reshape(-1, 3),
            np.column_stack([np.full(n_omega, north), vid(n_eta - 2, ring), vid(n_eta - 2, nxt)]),
        ])
        if _signed_mesh_volume(vertices, faces) < 0:  # a mirrored pose would flip the winding
            faces = faces[:, ::-1]
        return vertices, faces

    def sample_surface(self, n: int, seed: int | np.random.Generator = 0) -> np.ndarray:
        """``n`` world points (n, 3) on the surface, near-uniform in area: ``surface_points`` of
        ``sample_surface_angles``."""
        return self.surface_points(*self.sample_surface_angles(n, seed))

    def sample_surface_angles(self, n: int, seed: int | np.random.Generator = 0) -> tuple[np.ndarray, np.ndarray]:
        """(eta, omega) of ``n`` surface points near-uniform in area, each (n,) rad.

        Triangles of a fine parameter grid are chosen by systematic sampling of
        their cumulative 3D area (one point per 1/n of the area, in grid order,
        which spreads points far more evenly than independent draws), then a
        random point of each chosen triangle in parameter space is taken, so
        every sample lies on the exact surface (F = 1).
        """
        if n <= 0:
            return np.zeros(0), np.zeros(0)
        rng = np.random.default_rng(seed)
        n_eta = int(np.clip(np.sqrt(n) * 2, 32, 256))
        n_omega = 2 * n_eta
        eta, omega = self.grid_angles(n_eta, n_omega)
        grid_eta, grid_omega = np.meshgrid(eta, omega, indexing="ij")
        xyz = self.surface_points(grid_eta.ravel(), grid_omega.ravel()).reshape(*grid_eta.shape, 3)

        def corner(offset: np.ndarray) -> np.ndarray:  # that corner of every cell, (n_eta, n_omega, 3)
            return xyz[offset[0]:offset[0] + n_eta, offset[1]:offset[1] + n_omega]

        # Only the chosen triangles' corners are gathered; the cumulative area needs just the areas,
        # in grid order (cell, then triangle).
        areas = np.stack([corner_areas(*(corner(c) for c in t)) for t in _CELL_TRIANGLES], axis=-1).ravel()
        cumulative = np.cumsum(areas)
        targets = (np.arange(n) + rng.random()) / n * cumulative[-1]
        chosen = np.minimum(np.searchsorted(cumulative, targets), len(cumulative) - 1)
        cell, triangle = np.divmod(chosen, 2)
        row, col = np.divmod(cell, n_omega)
        offsets = _CELL_TRIANGLES[triangle]  # (n, 3 corners, 2)
        i, j = row[:, None] + offsets[..., 0], col[:, None] + offsets[..., 1]
        sample = uniform_in_triangles(np.stack([grid_eta[i, j], grid_omega[i, j]], axis=-1), rng)
        return sample[:, 0], sample[:, 1]

    # ---------------------------------------------------- mass properties
    @cached_property
    def _mass_properties(self) -> MassProperties:
        if self.is_bent:
            return _mesh_mass_properties(*self.mesh(128, 256))
        a3, kx, ky = self.a3, self.kx, self.ky

        def tapered_integral(p: int, q: int, r: int, t_poly: np.ndarray) -> float:
            # integral of x^p y^q z^r * poly(z/a3) over the canonical solid
            return sum(c * self._moment(p, q, r + k) / a3**k for k, c in enumerate(t_poly))

        jacobian = P.polymul([1.0, kx], [1.0, ky])  # (1 + kx t)(1 + ky t)
        volume = tapered_integral(0, 0, 0, jacobian)
        first_z = tapered_integral(0, 0, 1, jacobian)
        sxx = tapered_integral(2, 0, 0, P.polymul(P.polypow([1.0, kx], 2), jacobian))
        syy = tapered_integral(0, 2, 0, P.polymul(P.polypow([1.0, ky], 2), jacobian))
        szz = tapered_integral(0, 0, 2, jacobian)
        cz = first_z / volume
        szz_c = szz - volume * cz**2
        local_inertia = np.diag([syy + szz_c, sxx + szz_c, sxx + syy])
        centroid_local = np.array([0.0, 0.0, cz])
        return MassProperties(
            volume_m3=float(volume),
            centroid_m=self.part_to_world(centroid_local[None])[0],
            inertia_per_density_m5=self.rotation @ local_inertia @ self.rotation.T,
        )

    def _moment(self, p: int, q: int, r: int) -> float:
        """Integral of x^p y^q z^r over the canonical (undeformed) solid, m^(p+q+r+3)."""
        if p % 2 or q % 2 or r % 2:
            return 0.0
        e1, e2 = self.e1, self.e2
        log_c2 = (math.lgamma((p + 1) * e2 / 2) + math.lgamma((q + 1) * e2 / 2)
                  - 2 * np.log(2 / e2) - math.lgamma((p + q + 2) * e2 / 2 + 1))
        log_beta_z = _log_beta((r + 1) * e1 / 2, (p + q + 2) * e1 / 2 + 1)
        unit = 8.0 * (e1 / 2) * np.exp(log_c2 + log_beta_z)
        return float(unit * self.a1 ** (p + 1) * self.a2 ** (q + 1) * self.a3 ** (r + 1))

    @cached_property
    def surface_area_m2(self) -> float:
        """Surface area, m^2, from a fine watertight mesh (no closed form exists)."""
        vertices, faces = self.mesh(64, 128)
        return float(triangle_areas(vertices[faces]).sum())

    def mass_properties(self) -> MassProperties:
        """Volume (m^3), centroid (world, m) and unit-density inertia about the centroid."""
        return self._mass_properties

    @property
    def volume(self) -> float:
        """Volume, m^3."""
        return self._mass_properties.volume_m3

    @property
    def centroid(self) -> np.ndarray:
        """Centre of volume in world coordinates, m."""
        return self._mass_properties.centroid_m

    def principal_moments(self, density_kg_m3: float) -> np.ndarray:
        """Principal moments of inertia about the centroid, ascending, kg*m^2."""
        return np.linalg.eigvalsh(self._mass_properties.inertia_kg_m2(density_kg_m3))

    def parameters(self, names: tuple[str, ...] = SHAPE_FIELDS + BEND_FIELDS) -> dict[str, float]:
        """The named scalar parameters (default: all of them, shape then bending), by name."""
        return {name: getattr(self, name) for name in names}

    def __repr__(self) -> str:
        fields = ", ".join(f"{n}={v:.4g}" for n, v in self.parameters(SHAPE_FIELDS).items())
        bend = f", bend_k={self.bend_k:.4g}, bend_alpha={self.bend_alpha:.4g}" if self.is_bent else ""
        return f"Superquadric({fields}{bend}, translation={np.round(self.translation, 4).tolist()})"


def _as_points(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    return points


def _signed_pow(base: np.ndarray, exponent: float) -> np.ndarray:
    return np.sign(base) * np.abs(base) ** exponent


def _angle_center_to_param(theta: np.ndarray, e: float) -> np.ndarray:
    """Parameter angle whose superellipse point lies on the ray at polar angle ``theta``."""
    # tan(theta) = tan(param)^e  =>  param = atan(tan(theta)^(1/e)), quadrant kept.
    c, s = np.cos(theta), np.sin(theta)
    return np.arctan2(_signed_pow(s, 1.0 / e), _signed_pow(c, 1.0 / e))


def _log_beta(x: float, y: float) -> float:
    return float(math.lgamma(x) + math.lgamma(y) - math.lgamma(x + y))


def _signed_mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def _mesh_mass_properties(vertices: np.ndarray, faces: np.ndarray) -> MassProperties:
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.density = 1.0
    return MassProperties(
        volume_m3=float(mesh.volume),
        centroid_m=np.asarray(mesh.center_mass, dtype=float),
        inertia_per_density_m5=np.asarray(mesh.moment_inertia, dtype=float),
    )

"""Open parts: where a fitted superquadric's surface has no points of its part, and the shell that leaves.

A superquadric is convex, so a bowl, a mug or a spoon's bowl fitted by one is
solid and holds nothing. Their points say otherwise: they cover the
superquadric's surface except where the part is open (a mug's mouth, the
hollow side of a spoon). ``coverage`` marks the cells of the surface's
(eta, omega) grid that have points near them; ``shell_pieces`` turns the
covered cells into a wall of the given thickness, one small convex piece per
cell, so a physics engine that collides convex shapes sees the cavity.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from affordance_core.superquadric import Superquadric

if TYPE_CHECKING:
    from affordance_core.cloud import ToolCloud
    from affordance_core.model import ToolModel

N_ETA, N_OMEGA = 16, 32
"""Cells of the surface grid, pole to pole and around: the grid the scenes build open parts on, and on which a
variant keeps its base's openings (``alteration.apply_vector``). At 8 x 16 a mug's rim cells closed its mouth to
4 cm, barely a grain."""
OPEN_SHARE = 0.1
"""A part counts as open when at least this share of its surface cells has no points near it."""
INNER_WALL_SHARE = 0.1
"""Where a cloud's normals are a mesh's faces', an open part must also show its inside: at least this share of its
points facing into its superquadric (``FACING_IN_COS``). A scan leaves the side it never saw bare too (a bottle's
underside on the table), but every point it did see faces out, while a mouth shows the wall within. Set from the
shapes (``docs/tasks.md``), not from ratings."""
FACING_IN_COS = -0.5
"""A point faces into a superquadric when its normal is within 60 degrees of the surface's inward normal there."""


def reach_m(points: np.ndarray) -> float:
    """How near a point must be for a cell to count as covered, m: three median point spacings, at least 4 mm."""
    if len(points) < 2:
        return 0.004
    spacing = cKDTree(points).query(points, k=2)[0][:, 1]
    return max(0.004, 3.0 * float(np.median(spacing)))


def probes(sq: Superquadric, n_eta: int = N_ETA, n_omega: int = N_OMEGA) -> np.ndarray:
    """(3, n_eta, n_omega, 3): the surface points ``coverage`` tests for each cell, world m: its centre and two
    opposite corners."""
    eta, omega = sq.grid_angles(n_eta, n_omega)
    centre_eta, centre_omega = 0.5 * (eta[:-1] + eta[1:]), 0.5 * (omega[:-1] + omega[1:])
    tests = []
    for sample_eta, sample_omega in ((centre_eta, centre_omega), (eta[:-1], omega[:-1]), (eta[1:], omega[1:])):
        grid_e, grid_w = np.meshgrid(sample_eta, sample_omega, indexing="ij")
        tests.append(sq.surface_points(grid_e.ravel(), grid_w.ravel()).reshape(n_eta, n_omega, 3))
    return np.stack(tests)


def coverage(sq: Superquadric, points: np.ndarray, n_eta: int = N_ETA, n_omega: int = N_OMEGA,
             reach: float | None = None, others: Sequence[Superquadric] = ()) -> np.ndarray:
    """(n_eta, n_omega) bool: the cell's centre or one of two opposite corners (``probes``) has one of
    ``points`` (n, 3; m) within ``reach`` m (``reach_m`` when None), or its centre lies inside one of
    ``others`` (a handle's end hidden in a head is not an opening). Corners are tried too, so a cell the points
    cross only near its edge still counts."""
    points = np.asarray(points, float).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros((n_eta, n_omega), bool)
    reach = reach_m(points) if reach is None else reach
    tests = probes(sq, n_eta, n_omega)
    covered = np.zeros((n_eta, n_omega), bool)
    for other in others:
        covered |= other.inside_outside(tests[0].reshape(-1, 3)).reshape(n_eta, n_omega) < 1.0
    near = cKDTree(points).query(tests.reshape(-1, 3), distance_upper_bound=reach)[0]
    return covered | np.isfinite(near).reshape(3, n_eta, n_omega).any(axis=0)


def inner_wall_share(sq: Superquadric, cloud: ToolCloud, labels: Sequence[int]) -> float | None:
    """The share of the cloud's points of these part labels whose normals face into ``sq`` (``FACING_IN_COS``),
    where its normals are a mesh's faces' (``ToolCloud.normals_from_faces``); None where they may face either
    way, or the cloud has no labels."""
    if cloud.normals is None or not cloud.normals_from_faces or cloud.labels is None:
        return None
    mine = np.isin(cloud.labels, labels)
    if not mine.any():
        return 0.0
    facing = np.einsum("ij,ij->i", cloud.normals[mine], sq.surface_normals(cloud.points[mine]))
    return float(np.mean(facing < FACING_IN_COS))


def is_open(covered: np.ndarray, inner_share: float | None = None) -> bool:
    """Whether a part with this coverage is open: ``OPEN_SHARE`` of its cells bare and, where its normals say
    which side was seen (``inner_share``, from ``inner_wall_share``; None where they do not), ``INNER_WALL_SHARE``
    of its points facing in."""
    return bool(np.mean(~covered) >= OPEN_SHARE and (inner_share is None or inner_share >= INNER_WALL_SHARE))


def cell_of(sq: Superquadric, eta: np.ndarray, omega: np.ndarray, n_eta: int = N_ETA,
            n_omega: int = N_OMEGA) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) of the (n_eta, n_omega) grid cell that holds each surface parameter pair (eta, omega; rad).
    Cells are sectors of equal polar angle in the part's own frame, so a cell of one superquadric and the same
    cell of a reshaped copy are the same side of the part."""
    eta_edges, omega_edges = sq.grid_angles(n_eta, n_omega)
    row = np.clip(np.searchsorted(eta_edges, eta, side="right") - 1, 0, n_eta - 1)
    col = np.clip(np.searchsorted(omega_edges, omega, side="right") - 1, 0, n_omega - 1)
    return row, col


def cell_corners(sq: Superquadric, n_eta: int, n_omega: int) -> np.ndarray:
    """(n_eta, n_omega, 4, 3): each cell's four corners on the surface, world m."""
    eta, omega = sq.grid_angles(n_eta, n_omega)
    grid_e, grid_w = np.meshgrid(eta, omega, indexing="ij")
    corners = sq.surface_points(grid_e.ravel(), grid_w.ravel()).reshape(n_eta + 1, n_omega + 1, 3)
    return np.stack([corners[:-1, :-1], corners[:-1, 1:], corners[1:, 1:], corners[1:, :-1]], axis=2)


def cell_areas(sq: Superquadric, n_eta: int = N_ETA, n_omega: int = N_OMEGA) -> np.ndarray:
    """(n_eta, n_omega, 3): each cell's outward area vector, m^2 (half the cross product of its diagonals)."""
    corners = cell_corners(sq, n_eta, n_omega)
    area = 0.5 * np.cross(corners[:, :, 2] - corners[:, :, 0], corners[:, :, 3] - corners[:, :, 1])
    outward = np.sign(np.sum(area * (corners.mean(axis=2) - sq.centroid), axis=-1, keepdims=True))
    return area * outward


def mouth_direction(sq: Superquadric, covered: np.ndarray) -> np.ndarray | None:
    """The unit direction (3,) the bare cells face, their area-weighted outward normal; None when closed."""
    if covered.all():
        return None
    total = np.sum(cell_areas(sq, *covered.shape)[~covered], axis=0)
    norm = float(np.linalg.norm(total))
    return total / norm if norm > 1e-12 else None


def shell_pieces(sq: Superquadric, covered: np.ndarray, thickness_m: float) -> list[np.ndarray]:
    """The covered cells as a wall ``thickness_m`` thick: one (8, 3) vertex set per cell (world m), the cell's
    corners and the same moved inward along the surface normal. Each set's convex hull is one piece."""
    n_eta, n_omega = covered.shape
    corners = cell_corners(sq, n_eta, n_omega)[covered]  # (k, 4, 3)
    if len(corners) == 0:
        return []
    flat = corners.reshape(-1, 3)
    normals = sq.surface_normals(flat)
    # The wall is never thicker than a third of the way to the centre, so thin parts keep a wall.
    depth = np.minimum(thickness_m, np.linalg.norm(flat - sq.centroid, axis=1) / 3.0)[:, None]
    inner = (flat - depth * normals).reshape(corners.shape)
    return list(np.concatenate([corners, inner], axis=1))


@dataclass(frozen=True)
class ToolShapes:
    """A tool's collision pieces in the positioned frame (label -> vertex sets, m), its open parts and the
    action part's mouth (3,), None when the action part is closed."""

    pieces: dict[int, list[np.ndarray]]
    open_parts: tuple[int, ...]
    mouth: np.ndarray | None


def part_openings(model: ToolModel, n_eta: int, n_omega: int,
                  joined: tuple[Superquadric, tuple[int, ...]] | None = None, only: Sequence[int] | None = None
                  ) -> dict[int, tuple[Superquadric, np.ndarray, float | None]]:
    """Each part the scenes build, in the model's order: its superquadric, its covered cells on an
    (n_eta, n_omega) grid and its ``inner_wall_share`` (``is_open`` judges them). Cells count as covered by any
    of the tool's points, so a part split in two halves closes up again, and where they lie inside another
    part. ``joined``: the action part's superquadric and the labels it stands for (``ToolModel.joined``): the
    action part is judged on it, by all their points, the other labels joined are left out, and only the parts
    not joined count as cover. ``only``: judge these labels alone (the rest still cover)."""
    points = model.cloud.points
    reach = reach_m(points)
    surfaces = dict(model.parts)
    gone: tuple[int, ...] = ()
    if joined is not None:
        surfaces[model.action_label], gone = joined[0], joined[1][1:]
    judged = {}
    for label, sq in surfaces.items():
        if label in gone or (only is not None and label not in only):
            continue
        others = [other for key, other in surfaces.items() if key != label and key not in gone]
        labels = joined[1] if joined is not None and label == model.action_label else (label,)
        judged[label] = (sq, coverage(sq, points, n_eta, n_omega, reach, others),
                         inner_wall_share(sq, model.cloud, labels))
    return judged


def tool_shapes(model: ToolModel, n_eta: int, n_omega: int, wall_m: float,
                joined: tuple[Superquadric, tuple[int, ...]] | None = None) -> ToolShapes:
    """An open part (``is_open`` of its ``part_openings``) is its wall (``wall_m`` thick) over its covered cells;
    a closed one (or one with no covered cell to build a wall of) its solid mesh on the (n_eta, n_omega) grid.
    ``joined``: as ``part_openings``; the labels joined to the action part have no pieces."""
    judged = part_openings(model, n_eta, n_omega, joined)
    pieces, open_parts, mouth = {}, [], None
    for label in model.parts:
        if label not in judged:
            pieces[label] = []
            continue
        sq, covered, inner_share = judged[label]
        wall = shell_pieces(sq, covered, wall_m) if is_open(covered, inner_share) else []
        if wall:
            pieces[label] = wall
            open_parts.append(label)
            if label == model.action_label:
                mouth = mouth_direction(sq, covered)
        else:
            pieces[label] = [sq.mesh(n_eta, n_omega)[0]]
    return ToolShapes(pieces=pieces, open_parts=tuple(open_parts), mouth=mouth)

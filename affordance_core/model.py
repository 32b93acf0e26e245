"""The tool model: fitted parts -> the 10-vector, mass, inertia and the positioned tool.

Thesis 4.1, 4.5 and 5.3 (Algorithms 4-7); ../shared/DESIGN.md "Tool model
vector". Positioning puts the grasp part's long axis on +Z with the action
part above it, turns the action part towards the demo action vector +X and
sets the base of the tool (grasp axis, lowest point) at the origin.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from affordance_core import shells
from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError
from affordance_core.fitting import fit_superquadric_report
from affordance_core.preprocess import in_principal_frame
from affordance_core.superquadric import SHAPE_FIELDS, Superquadric

POOR_FIT_RELATIVE_RESIDUAL = 0.05
"""A part whose median residual exceeds this share of its mean semi-axis is flagged as a poor fit."""
POOR_FIT_INLIER_FRACTION = 0.5
"""A part whose fit explains fewer of its points than this is flagged as a poor fit."""
POOR_FIT_COVERAGE = 0.8
"""A part whose fitted surface lies near the tool's points over less than this share is flagged."""
_COVERAGE_SAMPLES = 2000

VECTOR_NAMES = SHAPE_FIELDS + ("angle_z", "angle_centers", "dist_centers")
"""The model vector's ten entries, in order (DESIGN.md)."""
VECTOR_INDEX = {name: i for i, name in enumerate(VECTOR_NAMES)}
"""Each entry's position in the model vector."""
INERTIA_NAMES = ("inertia_1_kg_m2", "inertia_2_kg_m2", "inertia_3_kg_m2")
"""Names of the principal moments of inertia about the centre of mass, ascending (kg*m^2)."""
COM_NAMES = ("com_x_m", "com_y_m", "com_z_m")
"""Names of the centre of mass's coordinates in the positioned frame (m)."""
NAIL_DISTANCE_M = 0.325
"""The nail's distance along X from the arm's base, m (the thesis' scene; ``strike.SceneParams`` too)."""
NAIL_HEIGHT_M = 0.05
"""The nail head's height below the pivot, m: the box it stands on (``strike.SceneParams``)."""
DEMO_ACTION_VECTOR = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class PartFit:
    """How well one part's superquadric explains its points.

    residual_m: median |radial distance| of the part's inlier points, m (how
    well the surface explains the points). coverage: share of the fitted
    surface within a tolerance of some tool point (how much of the surface the
    points support: it catches a part fitted far past its points, which the
    residual alone cannot). poor: flagged by ``POOR_FIT_RELATIVE_RESIDUAL``,
    ``POOR_FIT_INLIER_FRACTION`` or ``POOR_FIT_COVERAGE``.
    """

    label: int
    n_points: int
    residual_m: float
    relative_residual: float
    inlier_fraction: float
    coverage: float

    @property
    def poor(self) -> bool:
        return (self.relative_residual > POOR_FIT_RELATIVE_RESIDUAL or self.inlier_fraction < POOR_FIT_INLIER_FRACTION
                or self.coverage < POOR_FIT_COVERAGE)

    def to_dict(self) -> dict:
        return {"label": self.label, "points": self.n_points, "residual_m": self.residual_m,
                "relative_residual": self.relative_residual, "inlier_fraction": self.inlier_fraction,
                "coverage": self.coverage, "poor_fit": self.poor}


@dataclass(frozen=True, eq=False)
class ToolModel:
    """A positioned tool: its parts' superquadrics and the numbers learnt from.

    parts: label -> superquadric in the positioned frame (m). cloud: the tool's
    points in the same frame. vector: the ten model numbers (m, rad).
    mass_kg, density_kg_m3, center_of_mass_m (3,), inertia_kg_m2 (3, 3) about
    the centre of mass, principal_inertia_kg_m2 (3,) ascending. join: the
    labels a variant carries from its base's ``joined``, None for a base.
    """

    name: str
    grasp_label: int
    action_label: int
    parts: Mapping[int, Superquadric]
    cloud: ToolCloud
    vector: np.ndarray
    mass_kg: float
    density_kg_m3: float
    center_of_mass_m: np.ndarray
    inertia_kg_m2: np.ndarray
    principal_inertia_kg_m2: np.ndarray
    join: tuple[int, ...] | None = None
    """The labels ``joined`` stands for, the action's first, as a variant carries them from its base. None:
    found by ``joined_action``."""

    @property
    def named_vector(self) -> dict[str, float]:
        return {name: float(value) for name, value in zip(VECTOR_NAMES, self.vector)}

    @cached_property
    def joined(self) -> tuple[Superquadric, tuple[int, ...]]:
        """``joined_action`` of this tool, computed once: a scene built twice, or every variant of a base, reads
        it. A variant's ``join`` is fitted together however well one superquadric explains it (a variant moves
        its half from the other's shape on purpose), while the action part holds ``JOIN_ACTION_SHARE`` of its
        points; else the action part stands alone."""
        if self.join is None:
            return joined_action(self)
        action, labels = self.action_label, self.cloud.labels
        if np.sum(labels == action) < JOIN_ACTION_SHARE * np.sum(np.isin(labels, self.join)):
            return self.parts[action], (action,)
        return _fitted_together(self.cloud, list(self.join))[0], self.join

    @cached_property
    def action_openings(self) -> np.ndarray | None:
        """The action part's covered cells (read-only; ``shells.coverage`` on the ``shells.N_ETA`` x
        ``N_OMEGA`` grid, by the tool's points, other parts counting as cover, but not the parts ``joined`` to
        it: another stretch of the same surface, whose points and superquadric cover nothing, so a bowl's half
        keeps its own half and the scenes join it to the other again) when it is open (``shells.is_open``, its
        inner wall by its own points); None when closed.
        Computed once: every variant of a base reads it."""
        partners = self.joined[1][1:]
        others = [sq for label, sq in self.parts.items() if label != self.action_label and label not in partners]
        points = self.cloud.points
        if partners:
            points = points[~np.isin(self.cloud.labels, partners)]
        action = self.parts[self.action_label]
        covered = shells.coverage(action, points, others=others)
        covered.flags.writeable = False
        opened = shells.is_open(covered, shells.inner_wall_share(action, self.cloud, (self.action_label,)))
        return covered if opened else None


def long_axis(sq: Superquadric) -> np.ndarray:
    """World direction (3,) of the superquadric's longest semi-axis."""
    return sq.rotation[:, int(np.argmax(sq.scale))]


def composite_mass_properties(parts: Mapping[int, Superquadric], density_kg_m3: float):
    """Mass (kg), centre of mass (3,) and inertia (3, 3) about it (kg*m^2) of uniform-density parts.

    Part inertias are summed with the parallel-axis theorem; overlapping
    volume is counted once per part, as in the thesis.
    """
    props = [sq.mass_properties() for sq in parts.values()]
    volumes = np.array([p.volume_m3 for p in props])
    centroids = np.array([p.centroid_m for p in props])
    mass = density_kg_m3 * volumes.sum()
    com = (volumes[:, None] * centroids).sum(axis=0) / volumes.sum()
    offset = centroids - com
    shift = volumes[:, None, None] * (np.einsum("ij,ij->i", offset, offset)[:, None, None] * np.eye(3)
                                      - np.einsum("ij,ik->ijk", offset, offset))
    inertia = density_kg_m3 * (np.sum([p.inertia_per_density_m5 for p in props], axis=0) + shift.sum(axis=0))
    return float(mass), com, inertia


def positioning_transform(grasp: Superquadric, action: Superquadric, points: np.ndarray,
                          demo_action_vector: np.ndarray = DEMO_ACTION_VECTOR) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and translation (3,) of thesis Algorithm 4, as ``x -> R x + t``."""
    # 1. grasp axis onto +Z, the action part above the grasp part
    rotation = _rotation_between(long_axis(grasp), np.array([0.0, 0.0, 1.0]))
    if (rotation @ action.centroid)[2] < (rotation @ grasp.centroid)[2]:
        rotation = np.diag([-1.0, 1.0, -1.0]) @ rotation  # pi about Y
    # 2. the horizontal grasp -> action direction onto the demo vector, about Z.
    # An action part centred over the grasp axis (a frying pan, a pencil) has
    # no such direction; its thinnest axis, the face normal, takes its place.
    towards = rotation @ (action.centroid - grasp.centroid)
    if np.hypot(towards[0], towards[1]) < 0.02 * float(np.max(action.scale)):
        towards = rotation @ action.rotation[:, int(np.argmin(action.scale))]
    heading = np.arctan2(towards[1], towards[0]) if np.hypot(towards[0], towards[1]) > 1e-9 else 0.0
    target = np.arctan2(demo_action_vector[1], demo_action_vector[0])
    rotation = _rotation_z(target - heading) @ rotation
    # 3. base at the origin: grasp axis through x = y = 0, the lowest point at z = 0
    grasp_centre = rotation @ grasp.centroid
    lowest = (points @ rotation.T)[:, 2].min()
    translation = np.array([-grasp_centre[0], -grasp_centre[1], -lowest])
    return rotation, translation


def principal_axis(sq: Superquadric) -> np.ndarray:
    """World direction (3,) of the superquadric's most distinct semi-axis.

    That is the axis whose length differs most (in log ratio) from the other
    two: the long axis of a hammer head, the face normal of a pan. It does not
    depend on which part axis a fitter happened to call z.
    """
    log_a = np.log(sq.scale)
    distinctness = [abs(log_a[i] - np.delete(log_a, i).mean()) for i in range(3)]
    return sq.rotation[:, int(np.argmax(distinctness))]


def model_vector(grasp: Superquadric, action: Superquadric) -> np.ndarray:
    """The ten model numbers of positioned grasp and action parts (m, rad).

    angle_z: angle in [0, pi/2] between the action part's principal axis and Z.
    angle_centers: angle between the grasp and action centres seen from the
    base (origin). dist_centers: distance between the two centres, m.
    """
    angle_z = float(np.arccos(np.clip(abs(principal_axis(action)[2]), 0.0, 1.0)))
    c_grasp, c_action = grasp.centroid, action.centroid
    angle_centers = _angle_between(c_grasp, c_action)
    dist_centers = float(np.linalg.norm(c_action - c_grasp))
    return np.array([action.a1, action.a2, action.a3, action.e1, action.e2, action.kx, action.ky,
                     angle_z, angle_centers, dist_centers])


def build_tool_model(
    cloud: ToolCloud,
    parts: Mapping[int, Superquadric],
    grasp_label: int,
    action_label: int,
    *,
    density_kg_m3: float | None = None,
    mass_kg: float | None = None,
) -> ToolModel:
    """Position the tool and compute its vector, mass and inertia.

    Give exactly one of ``density_kg_m3`` (mass follows from the summed part
    volumes) or ``mass_kg`` (a measured mass; the density follows from it).
    """
    where = cloud.source or cloud.name
    if (density_kg_m3 is None) == (mass_kg is None):
        raise ToolInputError(where, "give either a density (material) or a measured mass, not both or neither")
    for label in (grasp_label, action_label):
        if label not in parts:
            raise ToolInputError(where, f"has no fitted part {label} (parts: {', '.join(map(str, sorted(parts)))})")
    if grasp_label == action_label:
        raise ToolInputError(where, "the grasp and action parts must differ")
    volume = sum(sq.volume for sq in parts.values())
    if mass_kg is not None:
        if not mass_kg > 0:
            raise ToolInputError(where, f"mass must be positive, got {mass_kg}")
        density_kg_m3 = mass_kg / volume
    rotation, translation = positioning_transform(parts[grasp_label], parts[action_label], cloud.points)
    placed = {label: sq.transformed(rotation, translation) for label, sq in parts.items()}
    placed_cloud = cloud.replace(points=cloud.points @ rotation.T + translation,
                                 normals=None if cloud.normals is None else cloud.normals @ rotation.T)
    mass, com, inertia = composite_mass_properties(placed, density_kg_m3)
    return ToolModel(
        name=cloud.name,
        grasp_label=grasp_label,
        action_label=action_label,
        parts=placed,
        cloud=placed_cloud,
        vector=model_vector(placed[grasp_label], placed[action_label]),
        mass_kg=mass,
        density_kg_m3=float(density_kg_m3),
        center_of_mass_m=com,
        inertia_kg_m2=inertia,
        principal_inertia_kg_m2=np.linalg.eigvalsh(inertia),
    )


def fit_parts(cloud: ToolCloud, *, taper: bool = True, seed: int = 0) -> tuple[dict[int, Superquadric], dict[int, PartFit]]:
    """Fit one superquadric to every labelled part of the cloud, with its fit quality."""
    if cloud.labels is None:
        raise ToolInputError(cloud.source or cloud.name, "the cloud has no part labels; segment it first")
    tree = cKDTree(cloud.points)
    spacing = float(np.median(tree.query(cloud.points[:: max(1, len(cloud) // 2000)], k=2)[0][:, 1]))
    # Fitted in the tool's own frame and moved back, so that a turned scan gets the same parts.
    own, centre, axes = in_principal_frame(cloud)
    superquadrics, fits = {}, {}
    for label in cloud.part_labels:
        part = own.part(int(label))
        try:
            report = fit_superquadric_report(part.points, part.normals, taper=taper, seed=seed)
        except ToolInputError as err:
            raise ToolInputError(cloud.source or cloud.name, f"part {label} can't be fitted: {err.problem}") from None
        sq = report.superquadric.transformed(axes, centre)
        tolerance = max(4.0 * spacing, 0.05 * float(np.min(sq.scale)))
        gap, _ = tree.query(sq.sample_surface(_COVERAGE_SAMPLES, seed=seed))
        superquadrics[int(label)] = sq
        fits[int(label)] = PartFit(label=int(label), n_points=report.n_points, residual_m=report.residual_m,
                                   relative_residual=report.residual_m / float(np.mean(sq.scale)),
                                   inlier_fraction=report.inlier_fraction,
                                   coverage=float(np.mean(gap <= tolerance)))
    return superquadrics, fits


JOIN_INLIER_FRACTION = 0.98
"""Two parts are one surface split in two when one superquadric fitted to their points together explains at least
this share of them (``joined_action``). Set from the shapes, not from any rating: on ToolWeb's 116 tools every
bowl's two halves are explained 0.997-1.000, plate_1's and bottle_9's too, the next pair (a chopstick) 0.965 and
a mug's body and handle 0.91-0.93."""
JOIN_ACTION_SHARE = 1.0 / 3.0
"""...and only when the action part holds at least this share of the points fitted together, so that an action
part mostly inside another (a variant's shrunken head) is never rebuilt on its neighbour's surface. Every join on
ToolWeb has the action part holding half its pair's points or more (bowls 0.50-0.57, bottle_9 0.81, plate_1 0.95)."""


def _fitted_together(cloud: ToolCloud, labels: Sequence[int]) -> tuple[Superquadric, PartFit]:
    """One superquadric fitted (``fit_parts``, in their own frame) to the points of ``labels`` taken as one part."""
    together = cloud.select(np.isin(cloud.labels, labels))
    parts, fits = fit_parts(together.replace(labels=np.full(len(together.points), labels[0])))
    return parts[labels[0]], fits[labels[0]]


def joined_action(model: ToolModel) -> tuple[Superquadric, tuple[int, ...]]:
    """The action part as the surface it belongs to: joined with every other part that one superquadric, fitted
    to their points together, explains with them (``JOIN_INLIER_FRACTION``, ``JOIN_ACTION_SHARE``), as ToolWeb
    cuts its bowls into two halves, each fitted out to a whole, closed bowl. Returns that superquadric (the
    action part's own where nothing joins it) and the labels joined, the action's first. Only the surface
    joins: mass and inertia stay each part's, and the hand still holds the grasp part."""
    cloud, action = model.cloud, model.action_label
    if cloud.labels is None:
        return model.parts[action], (action,)
    own = int(np.sum(cloud.labels == action))
    pairs = {}
    for label in model.parts:
        count = int(np.sum(cloud.labels == label))
        if label != action and own >= JOIN_ACTION_SHARE * (own + count):
            pairs[label] = _fitted_together(cloud, [action, label])
    joined = [label for label, (_, fit) in pairs.items() if fit.inlier_fraction >= JOIN_INLIER_FRACTION]
    if not joined:
        return model.parts[action], (action,)
    if len(joined) == 1:
        return pairs[joined[0]][0], (action, joined[0])
    return _fitted_together(cloud, [action, *joined])[0], (action, *joined)


def nearest_part(cloud: ToolCloud, point: Sequence[float]) -> int:
    """The label of the part holding the cloud point nearest to ``point`` (m), as in thesis 4.5.1."""
    if cloud.labels is None:
        raise ToolInputError(cloud.source or cloud.name, "the cloud has no part labels; segment it first")
    point = np.asarray(point, dtype=float).reshape(3)
    return int(cloud.labels[np.argmin(np.linalg.norm(cloud.points - point, axis=1))])


def strike_point_m(model: ToolModel) -> np.ndarray:
    """The positioned tool's striking point (3,), m: the action part's farthest point along +X, at the
    height of the action centre (thesis Algorithm 7).

    Of its cloud points as in the thesis, or of its superquadric's surface
    when a variant's part lies wholly inside another part and has no points
    of its own.
    """
    action = model.parts[model.action_label]
    points = model.cloud.points[model.cloud.labels == model.action_label] \
        if model.cloud.labels is not None else model.cloud.points
    if len(points) == 0:
        points = action.mesh(16, 32)[0]
    return np.array([points[:, 0].max(), 0.0, action.centroid[2]])


def x_offset_m(model: ToolModel, target_distance_m: float = NAIL_DISTANCE_M,
               target_height_m: float = NAIL_HEIGHT_M) -> float:
    """Distance along X from the nail to place the pivot so the swung tool meets the nail (Algorithm 7).

    The tool swings about the Y axis through its base. At radius R from the
    pivot its striking point (:func:`strike_point_m`) reaches the nail head,
    ``target_height_m`` below the pivot, at a horizontal distance
    sqrt(R^2 - h^2). A model input of the predictors (the thesis' X-offset);
    the simulated arm places itself (``hammering.build_spec``).
    """
    radius = float(np.linalg.norm(strike_point_m(model)))
    reach = np.sqrt(max(radius**2 - target_height_m**2, 0.0))
    return float(target_distance_m - reach)


def _angle_between(u: np.ndarray, v: np.ndarray) -> float:
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    if nu == 0 or nv == 0:
        return 0.0
    return float(np.arccos(np.clip(np.dot(u, v) / (nu * nv), -1.0, 1.0)))


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``u`` onto direction ``v`` (Rodrigues)."""
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), float(np.dot(u, v))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # opposite: half a turn about any axis perpendicular to u
        perpendicular = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        perpendicular /= np.linalg.norm(perpendicular)
        return 2.0 * np.outer(perpendicular, perpendicular) - np.eye(3)
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * kx @ kx

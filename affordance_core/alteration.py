"""Altering a tool model by a model vector: the positioned tool that realises a variant.

Thesis 4.4.2 and Algorithm 3 (ModifyActionPart); ../shared/DESIGN.md "Tool
model vector". An alteration changes a base tool's action part only: scale,
shape and taper replace the action superquadric's own parameters, angle_z
tilts it about its centre, angle_centers and dist_centers move its centre
about the tool's base. The old action part and its points are removed and
the new superquadric is sampled in their place, bare where an open part
was (the thesis kept the old points, so shrinking a part had no effect).
SI units: metres, radians, kg.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError
from affordance_core.model import VECTOR_INDEX, VECTOR_NAMES, ToolModel, build_tool_model, principal_axis
from affordance_core.superquadric import E_MAX, E_MIN, K_MAX, Superquadric
from affordance_core import shells

_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])

A_MIN_M = 1e-3
"""Smallest action semi-axis, m."""
A_MAX_M = 1.0
"""Largest action semi-axis, m (no hand tool is two metres across)."""
DIST_MIN_M = 1e-3
"""Smallest grasp-action centre distance, m."""
DIST_MAX_M = 2.0
"""Largest grasp-action centre distance, m."""
VALID_LOW = np.array([A_MIN_M] * 3 + [E_MIN] * 2 + [-K_MAX] * 2 + [0.0, 0.0, DIST_MIN_M])
"""Model-independent lower limits of the ten vector entries."""
VALID_HIGH = np.array([A_MAX_M] * 3 + [E_MAX] * 2 + [K_MAX] * 2 + [np.pi / 2, np.pi / 2, DIST_MAX_M])
"""Model-independent upper limits of the ten vector entries."""


# ---------------------------------------------------------------- clamping
def angle_centers_limit(grasp_height_m: float, dist_centers_m: float) -> float:
    """Largest angle_centers keeping the action centre no lower than the grasp centre: atan(d / g).

    Positioning (thesis Algorithm 4) flips a tool whose action centre is below
    its grasp centre, so beyond this angle the requested tool is not the one
    that would be simulated.
    """
    if grasp_height_m <= 0:
        return float(np.pi / 2)
    return float(min(np.pi / 2, math.atan2(dist_centers_m, grasp_height_m)))


def clamp_vector(vector: Sequence[float], model: ToolModel | None = None) -> np.ndarray:
    """The vector clamped to valid ranges: a in [1 mm, 1 m], e in [0.1, 2], K in [-1, 1],
    angles in [0, pi/2], dist in [1 mm, 2 m]; with a model also angle_centers <= atan(d / g)
    (g: the grasp centre's distance from the base)."""
    v = np.asarray(vector, dtype=float).reshape(-1)
    if v.shape != (len(VECTOR_NAMES),) or not np.all(np.isfinite(v)):
        raise ValueError(f"a model vector has {len(VECTOR_NAMES)} finite numbers, got {vector}")
    v = np.clip(v, VALID_LOW, VALID_HIGH)
    if model is not None:
        g = float(np.linalg.norm(model.parts[model.grasp_label].centroid))
        i = VECTOR_INDEX["angle_centers"]
        v[i] = min(v[i], angle_centers_limit(g, v[VECTOR_INDEX["dist_centers"]]))
    return v


# ---------------------------------------------------------------- realising
def apply_vector(model: ToolModel, vector: Sequence[float], *, seed: int = 0) -> ToolModel:
    """A new positioned tool whose action part realises ``vector`` (clamped by ``clamp_vector``).

    a1..ky replace the action superquadric's parameters, its centroid kept;
    angle_z tilts it about its centroid around the axis perpendicular to Z and
    its principal axis (Y for a head lying along X; the +X end rises as
    angle_z falls); angle_centers and dist_centers place its centroid in the
    vertical plane through the base, the grasp centre and the old action
    centre (+X when that was on the axis): at the requested angle seen from
    the base and the requested distance from the grasp centre (the thesis'
    rotation about Y and offset scaling, solved together so that both hold).
    A bent action part's curvature is reduced where needed to stay valid.

    The action part's points are removed and replaced by area-uniform samples
    of the new superquadric at the old point density (seeded by ``seed``),
    except where an open part (``ToolModel.action_openings``: a mug's mouth, a spoon's
    hollow) had none: the same cells of the new part get no points, so it
    holds what its shape lets it hold (the scenes judge the cells again by
    every part's points, so a handle tilted over the mouth covers some, and
    cells smaller than the reach open wider). Surface of other parts that the old action
    part hid is sampled in, and
    other points now inside the new part are dropped. Parts joined to the action
    part (``ToolModel.joined``: a bowl cut in two halves) are the same surface:
    they neither hide nor cover it, lose no points inside it, and the variant
    stays joined to them (``ToolModel.join``). Other parts are unchanged. Density is kept, so
    mass follows the new volume. The result is
    rebuilt by ``build_tool_model``; its vector equals the clamped request
    except where repositioning moves it (a part now below the base) or the
    principal axis of the new action part is a different axis (angle_z).
    """
    where = model.cloud.source or model.name
    if model.cloud.labels is None:
        raise ToolInputError(where, "the model's cloud has no part labels")
    target = clamp_vector(vector, model)
    old = model.parts[model.action_label]
    rng = np.random.default_rng(seed)

    new = _new_action(model, target)
    others = {label: sq for label, sq in model.parts.items() if label != model.action_label}
    partners = model.joined[1][1:]
    cloud = _resampled_cloud(model.cloud, model.action_label, old, new, others, rng, model.action_openings,
                             joined=partners)
    parts = {**others, model.action_label: new}
    result = build_tool_model(cloud, parts, model.grasp_label, model.action_label,
                              density_kg_m3=model.density_kg_m3)
    # A bowl's halves stay one surface however far the variant takes its half from the other's shape.
    return replace(result, name=model.name, join=model.joined[1] if partners else None)


def _new_action(model: ToolModel, target: np.ndarray) -> Superquadric:
    grasp, old = model.parts[model.grasp_label], model.parts[model.action_label]
    new = _tilted(_reshaped(old, target), target[VECTOR_INDEX["angle_z"]])
    return new.transformed(np.eye(3), _placed_centre(grasp.centroid, old.centroid, target) - new.centroid)


def stays_above_base(model: ToolModel, vector: np.ndarray) -> bool:
    """Whether the new action part stays 1 mm above the base, so repositioning leaves the vector be."""
    vertices, _ = _new_action(model, vector).mesh(16, 32)
    labels = model.cloud.labels
    others = model.cloud.points if labels is None else model.cloud.points[labels != model.action_label]
    floor = float(others[:, 2].min()) if len(others) else 0.0
    return float(vertices[:, 2].min()) >= min(floor, 0.0) + 1e-3  # 1 mm: the coarse mesh sits inside


def _reshaped(sq: Superquadric, v: np.ndarray) -> Superquadric:
    a1, a2, a3, e1, e2, kx, ky = (float(x) for x in v[:7])
    bend_k = sq.bend_k
    if bend_k and abs(bend_k) * max(a1, a2) >= 0.99:
        bend_k = math.copysign(0.99 / max(a1, a2), bend_k)
    new = sq.replace(a1=a1, a2=a2, a3=a3, e1=e1, e2=e2, kx=kx, ky=ky, bend_k=bend_k)
    return new.transformed(np.eye(3), sq.centroid - new.centroid)


def _oriented_principal_axis(sq: Superquadric) -> np.ndarray:
    """The principal axis signed upwards; a horizontal one towards +X (then +Y)."""
    p = principal_axis(sq)
    for axis in (_Z, _X, _Y):
        if abs(p @ axis) > 1e-9:
            return p if p @ axis > 0 else -p
    return p


def _tilted(sq: Superquadric, angle_z: float) -> Superquadric:
    p = _oriented_principal_axis(sq)
    delta = angle_z - float(np.arccos(np.clip(p[2], 0.0, 1.0)))
    if abs(delta) < 1e-15:
        return sq
    axis = np.cross(_Z, p)
    axis = _Y if np.linalg.norm(axis) < 1e-12 else axis / np.linalg.norm(axis)
    rotation = _rodrigues(axis, delta)  # turns p away from Z by delta
    centre = sq.centroid
    return sq.transformed(rotation, centre - rotation @ centre)


def _placed_centre(c_grasp: np.ndarray, c_action: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Action centre at angle phi from the grasp centre seen from the base and distance d from it."""
    phi, d = float(v[VECTOR_INDEX["angle_centers"]]), float(v[VECTOR_INDEX["dist_centers"]])
    g = float(np.linalg.norm(c_grasp))
    up = c_grasp / g if g > 1e-12 else _Z
    side = c_action - (c_action @ up) * up
    if np.linalg.norm(side) < 1e-9:
        side = _X - (_X @ up) * up
    side = side / np.linalg.norm(side)
    # |rho (sin phi side + cos phi up) - g up| = d  =>  rho^2 - 2 rho g cos phi + g^2 - d^2 = 0
    rho = g * math.cos(phi) + math.sqrt(max(d * d - (g * math.sin(phi)) ** 2, 0.0))
    return rho * (math.sin(phi) * side + math.cos(phi) * up)


def _exposed(points: np.ndarray, hiders: Iterable[Superquadric]) -> np.ndarray:
    keep = np.ones(len(points), dtype=bool)
    for sq in hiders:
        keep &= ~sq.contains(points)
    return keep


OPEN_REALISATION = "2"
"""How a variant of a base with an open action part is realised: since 2 it keeps the base's openings (before,
the new part was sampled all over and so closed). The base's key names it (``rows.base_key``), so such rows
realised before are recomputed; a closed part is realised as it always was."""
JOINED_REALISATION = "2"
"""How a variant of a base whose action part has parts joined to it (``ToolModel.joined``: a bowl cut in two) is
realised: the joined parts neither hide nor cover the action part, so a bowl's half keeps its own cells, and the
variant stays joined to them while its action part holds ``model.JOIN_ACTION_SHARE`` of their points
(``ToolModel.join``). Before, the other half's superquadric hid most of the new half's samples, and 3 of bowl_5's
first 6 local variants came out closed, holding nothing. Named in the base's key."""


def _resampled_cloud(cloud: ToolCloud, action_label: int, old: Superquadric, new: Superquadric,
                     others: Mapping[int, Superquadric], rng: np.random.Generator,
                     covered: np.ndarray | None, joined: Sequence[int] = ()) -> ToolCloud:
    is_action = cloud.labels == action_label
    # A part joined to the action part is one surface with it (a bowl's other half): it hides none of it.
    others = {label: sq for label, sq in others.items() if label not in joined}
    n_old = int(is_action.sum())
    # points per m^2 of exposed surface: from the old action part, else the whole tool
    probe_eta, probe_omega = old.sample_surface_angles(4000, seed=rng)
    on_points = _exposed(old.surface_points(probe_eta, probe_omega), others.values())
    if joined and covered is not None:  # a half's points lie on its covered cells only, its partner on the rest
        on_points &= covered[shells.cell_of(old, probe_eta, probe_omega, *covered.shape)]
    exposed_old = old.surface_area_m2 * float(on_points.mean())
    if n_old > 0 and exposed_old > 0:
        density = n_old / exposed_old
    else:
        density = len(cloud) / sum(sq.surface_area_m2 for sq in (old, *others.values()))

    points, normals, labels = [], [], []

    def add(sample: np.ndarray, sq: Superquadric, label: int, facing: np.ndarray | None = None) -> None:
        points.append(sample)
        normals.append(sq.surface_normals(sample) * (1.0 if facing is None else facing[:, None]))
        labels.append(np.full(len(sample), label, dtype=np.int64))

    # other parts' points now inside the new part go, except a joined part's, which are its own surface
    kept = ~is_action & (~new.contains(cloud.points) | np.isin(cloud.labels, joined))
    points.append(cloud.points[kept])
    normals.append(None if cloud.normals is None else cloud.normals[kept])
    labels.append(cloud.labels[kept])
    for label, sq in others.items():  # surface the old action part hid and the new one does not
        sample = sq.sample_surface(max(1, round(density * sq.surface_area_m2)), seed=rng)
        sample = sample[old.contains(sample) & ~new.contains(sample)
                        & _exposed(sample, [o for k, o in others.items() if k != label])]
        add(sample, sq, label)
    eta, omega = new.sample_surface_angles(max(1, round(density * new.surface_area_m2)), seed=rng)
    sample = new.surface_points(eta, omega)
    keep = _exposed(sample, others.values())
    if covered is not None:  # an open part stays open: the new one has no points where the old one had none
        keep &= covered[shells.cell_of(new, eta, omega, *covered.shape)]
        # nor near the points by which the scenes find a cell bare, so its new cells are found bare too
        bare_probes = shells.probes(new, *covered.shape)[:, ~covered].reshape(-1, 3)
        reach = shells.reach_m(cloud.points)
        keep &= ~np.isfinite(cKDTree(bare_probes).query(sample, distance_upper_bound=reach)[0])
    add(sample[keep], new, action_label, _seen_facing(cloud, is_action, old, eta[keep], omega[keep]))
    return cloud.replace(points=np.vstack(points), labels=np.concatenate(labels),
                         normals=None if cloud.normals is None else np.vstack(normals))


def _seen_facing(cloud: ToolCloud, is_action: np.ndarray, old: Superquadric, eta: np.ndarray,
                 omega: np.ndarray) -> np.ndarray | None:
    """Where the cloud's normals are a mesh's faces' (``ToolCloud.normals_from_faces``): +1 or -1 for each new
    action point at (eta, omega), the way the old action part's point nearest the same (eta, omega) on it faced
    (out of or into it), so the side a scan saw, and the inner wall an open part shows (``shells.is_open``), map
    with the surface; None otherwise (the new points face out)."""
    if cloud.normals is None or not cloud.normals_from_faces or not is_action.any():
        return None
    own = cloud.points[is_action]
    facing_in = np.einsum("ij,ij->i", cloud.normals[is_action], old.surface_normals(own)) < shells.FACING_IN_COS
    nearest = cKDTree(own).query(old.surface_points(eta, omega))[1]
    return np.where(facing_in[nearest], -1.0, 1.0)


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k

"""Tool variants: altered model vectors and the positioned tools that realise them.

Thesis 4.4.2 and Algorithm 3 (ModifyActionPart); ../shared/DESIGN.md "Tool
model vector". A variant changes a base tool's action part only: scale,
shape and taper replace the action superquadric's own parameters, angle_z
tilts it about its centre, angle_centers and dist_centers move its centre
about the tool's base. The old action part and its points are removed and
the new superquadric is sampled in their place, bare where an open part
was (the thesis kept the old points, so shrinking a part had no effect).
Designs: the thesis' one-parameter-at-a-time ``sweep``, and space-filling
Sobol designs over bounds learnt from fitted tools (``sobol``, the thesis'
proposed fix for its coverage) or around the base's own vector
(``local``). SI units: metres, radians, kg.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError
from affordance_core.model import VECTOR_NAMES, ToolModel, build_tool_model, principal_axis
from affordance_core.superquadric import E_MAX, E_MIN, K_MAX, Superquadric
from affordance_core import shells
from affordance_core import task as tasks
from affordance_core.task import DEFAULT_TASK, known_task

A_MIN_M = 1e-3
"""Smallest action semi-axis, m."""
A_MAX_M = 1.0
"""Largest action semi-axis, m (no hand tool is two metres across)."""
DIST_MIN_M = 1e-3
"""Smallest grasp-action centre distance, m."""
DIST_MAX_M = 2.0
"""Largest grasp-action centre distance, m."""
ID_DECIMALS = 9
"""Vector entries are rounded to this many decimals (1 nm, 1 nrad) before hashing."""

VALID_LOW = np.array([A_MIN_M] * 3 + [E_MIN] * 2 + [-K_MAX] * 2 + [0.0, 0.0, DIST_MIN_M])
"""Model-independent lower limits of the ten vector entries."""
VALID_HIGH = np.array([A_MAX_M] * 3 + [E_MAX] * 2 + [K_MAX] * 2 + [np.pi / 2, np.pi / 2, DIST_MAX_M])
"""Model-independent upper limits of the ten vector entries."""
LOG_SCALED = np.array([True] * 3 + [False] * 6 + [True])
"""Entries that are positive lengths: stepped multiplicatively, sampled and padded in log space."""

METHODS = ("sweep", "sobol", "local")
"""How variants are designed: one entry at a time (``sweep``), space-filling over every tool's bounds (``sobol``)
or space-filling around the base's own vector (``local``)."""
LOCAL_SPREAD = np.array([1.5] * 3 + [0.3] * 2 + [0.3] * 2 + [math.radians(15.0)] * 2 + [1.25])
"""How far ``local`` goes each way from the base: a factor for the lengths (a1..a3 1.5, dist_centers 1.25), an
offset for the rest (e and K 0.3, angles 15 degrees). Chosen, not fitted: a change a person would call "the same
kind of tool, made otherwise" (a spoon half as broad again, a blade tilted a little)."""

_IDX = {name: i for i, name in enumerate(VECTOR_NAMES)}
_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])


# ---------------------------------------------------------------- stepping
@dataclass(frozen=True)
class Step:
    """How the sweep steps one vector entry.

    Multiplicative (``factor`` > 1): value * factor**+-i. Additive: steps of
    ``span_to_limit / steps`` towards each limit, at most ``max_step`` and at
    least ``min_step`` (so each direction reaches its limit in about ``steps``
    steps without useless sub-degree crumbs).
    """

    factor: float | None = None
    max_step: float | None = None
    min_step: float | None = None


SWEEP_STEPS: Mapping[str, Step] = {
    "a1": Step(factor=1.07), "a2": Step(factor=1.07), "a3": Step(factor=1.07),
    "e1": Step(max_step=0.1, min_step=0.01), "e2": Step(max_step=0.1, min_step=0.01),
    "kx": Step(max_step=0.1, min_step=0.02), "ky": Step(max_step=0.1, min_step=0.02),
    "angle_z": Step(max_step=math.radians(5.0), min_step=math.radians(1.0)),
    "angle_centers": Step(max_step=math.radians(5.0), min_step=math.radians(1.0)),
    "dist_centers": Step(factor=1.05),
}
"""Default sweep steps: 7% scale, e and K to their limits (<= 0.1), 5 degree angles, 5% distance."""


# ---------------------------------------------------------------- variants
def _rounded(vector: Iterable[float]) -> list[str]:
    out = []
    for v in vector:
        text = f"{round(float(v), ID_DECIMALS):.{ID_DECIMALS}f}"
        out.append("0." + "0" * ID_DECIMALS if float(text) == 0.0 else text)  # no "-0.0"
    return out


def variant_id(base_name: str, vector: Sequence[float], sim_version: str | None = None,
               task: str = DEFAULT_TASK) -> str:
    """16 hex chars of sha256 over the base tool name, the rounded vector, the task (hammering's ids name
    none, as before there were others) and its simulator version."""
    version = tasks.sim_version(task) if sim_version is None else sim_version
    named = [] if task == DEFAULT_TASK else [f"task={task}"]
    payload = "|".join([base_name, ",".join(_rounded(vector)), *named, f"sim={version}"])
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Variant:
    """One tool variant: a base tool, how it was made, the requested 10-vector (m, rad) and the task it is
    simulated for.

    parameter: the one vector entry changed (sweep), else None (base or
    Sobol). The vector is the request; ``apply_vector`` realises it and the
    realised ``ToolModel.vector`` may differ where positioning or the
    principal-axis choice moves it (see ``apply_vector``).
    """

    base_name: str
    method: str
    parameter: str | None
    vector: tuple[float, ...]
    task: str = DEFAULT_TASK

    def __post_init__(self) -> None:
        vector = tuple(float(v) for v in self.vector)
        if len(vector) != len(VECTOR_NAMES) or not all(math.isfinite(v) for v in vector):
            raise ValueError(f"a variant vector has {len(VECTOR_NAMES)} finite numbers, got {self.vector}")
        if self.method not in METHODS:
            raise ValueError(f"variant method is one of {', '.join(METHODS)}, got {self.method!r}")
        if self.parameter is not None and self.parameter not in VECTOR_NAMES:
            raise ValueError(f"unknown vector entry {self.parameter!r}")
        known_task(self.task)
        object.__setattr__(self, "vector", vector)

    @property
    def variant_id(self) -> str:
        """Stable id: base name, vector (rounded to 1e-9), task and its simulator version at call time."""
        return variant_id(self.base_name, self.vector, task=self.task)

    @property
    def named_vector(self) -> dict[str, float]:
        return dict(zip(VECTOR_NAMES, self.vector))

    def to_dict(self) -> dict[str, object]:
        """A flat record (id, base, method, parameter, task, the ten entries) for a table."""
        return {"variant_id": self.variant_id, "base": self.base_name, "method": self.method,
                "parameter": self.parameter, "task": self.task, **self.named_vector}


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
        i = _IDX["angle_centers"]
        v[i] = min(v[i], angle_centers_limit(g, v[_IDX["dist_centers"]]))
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
    new = _tilted(_reshaped(old, target), target[_IDX["angle_z"]])
    return new.transformed(np.eye(3), _placed_centre(grasp.centroid, old.centroid, target) - new.centroid)


def _stays_above_base(model: ToolModel, vector: np.ndarray) -> bool:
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
    phi, d = float(v[_IDX["angle_centers"]]), float(v[_IDX["dist_centers"]])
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

    def add(sample: np.ndarray, sq: Superquadric, label: int) -> None:
        points.append(sample)
        normals.append(sq.surface_normals(sample))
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
    add(sample[keep], new, action_label)
    return cloud.replace(points=np.vstack(points), labels=np.concatenate(labels),
                         normals=None if cloud.normals is None else np.vstack(normals))


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k


# ---------------------------------------------------------------- sweep
def _sweep_values(value: float, low: float, high: float, step: Step, steps: int) -> list[float]:
    out = []
    for direction, limit in ((-1, low), (+1, high)):
        if step.factor is not None:
            raw = [value * step.factor ** (direction * i) for i in range(1, steps + 1)]
        else:
            size = float(np.clip(abs(limit - value) / steps, step.min_step, step.max_step))
            raw = [value + direction * size * i for i in range(1, steps + 1)]
        out.extend(float(np.clip(x, low, high)) for x in raw)
    return out


def sweep(base: ToolModel, base_name: str, steps: int = 18,
          step_sizes: Mapping[str, Step] = SWEEP_STEPS) -> list[Variant]:
    """The base vector and, one entry at a time, ``steps`` steps down and up (thesis Algorithm 3).

    Values are clamped to ``clamp_vector``'s ranges for this base (angle_centers
    also above the positioner's on-axis threshold when the base's action part is
    off the axis); duplicates after clamping are dropped, the base first, and so
    are values whose new action part would reach below the base (repositioning
    would then change the other entries). About 36 per entry: 326 variants for
    the built-in hammer, 275 for the pencil, 318 for the frying pan.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    start = clamp_vector(base.vector, base)
    variants = [Variant(base_name, "sweep", None, tuple(start))]
    seen = {tuple(_rounded(start))}
    g = float(np.linalg.norm(base.parts[base.grasp_label].centroid))
    for name in VECTOR_NAMES:
        i = _IDX[name]
        low, high = float(VALID_LOW[i]), float(VALID_HIGH[i])
        if name == "angle_centers":
            high = angle_centers_limit(g, start[_IDX["dist_centers"]])
            low = min(start[i], _off_axis_angle(base))
        for value in _sweep_values(float(start[i]), low, high, step_sizes[name], steps):
            vector = start.copy()
            vector[i] = value
            vector = clamp_vector(vector, base)
            key = tuple(_rounded(vector))
            if key not in seen:
                seen.add(key)
                if not _stays_above_base(base, vector):
                    continue
                variants.append(Variant(base_name, "sweep", name, tuple(vector)))
    return variants


def _off_axis_angle(model: ToolModel) -> float:
    """Smallest angle_centers whose action centre stays clearly off the grasp axis.

    Positioning (Algorithm 4) turns a tool whose action centre sits within 2%
    of the action part's size of the grasp axis by the action part's thinnest
    axis instead; a sweep that moved the centre onto the axis would turn the tool.
    """
    action = model.parts[model.action_label]
    c = action.centroid
    radius = float(np.linalg.norm(c))
    if radius == 0:
        return 0.0
    offset = 0.05 * float(np.max(action.scale))
    return float(math.asin(min(1.0, offset / radius)))


# ---------------------------------------------------------------- sobol
@dataclass(frozen=True)
class VectorBounds:
    """Lower and upper limits (10 each, m and rad) of the model vector, in ``VECTOR_NAMES`` order."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        low = tuple(float(x) for x in self.low)
        high = tuple(float(x) for x in self.high)
        n = len(VECTOR_NAMES)
        if len(low) != n or len(high) != n:
            raise ValueError(f"bounds have {n} entries each, got {len(low)} and {len(high)}")
        if not all(math.isfinite(x) for x in low + high) or any(lo > hi for lo, hi in zip(low, high)):
            raise ValueError(f"bounds must be finite with low <= high, got {low}, {high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def named(self) -> dict[str, tuple[float, float]]:
        return {name: (lo, hi) for name, lo, hi in zip(VECTOR_NAMES, self.low, self.high)}

    def contains(self, vector: Sequence[float], tol: float = 1e-12) -> bool:
        v = np.asarray(vector, dtype=float)
        return bool(np.all(v >= np.array(self.low) - tol) and np.all(v <= np.array(self.high) + tol))


def shipped_bounds() -> VectorBounds:
    """The bounds learnt from the ToolWeb tools' fitted vectors, shipped with the package.

    Made by ``scripts/learn_vector_bounds.py``; see the file's ``source``.
    """
    import json
    from pathlib import Path

    payload = json.loads((Path(__file__).parent / "data" / "vector_bounds.json").read_text())
    if payload["names"] != list(VECTOR_NAMES):
        raise ValueError("vector_bounds.json lists other vector entries than VECTOR_NAMES")
    return VectorBounds(tuple(payload["low"]), tuple(payload["high"]))


def bounds_from_vectors(vectors: Sequence[Sequence[float]] | np.ndarray, margin: float = 0.1) -> VectorBounds:
    """Bounds spanning fitted tool vectors (N, 10), padded by ``margin`` of each span, clamped valid.

    Lengths (a1..a3, dist) are padded in log space (a factor (hi/lo)**margin
    each side), the rest linearly. A zero span stays a point.
    """
    v = np.asarray(vectors, dtype=float)
    if v.ndim != 2 or v.shape[1] != len(VECTOR_NAMES) or len(v) == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"vectors must be a non-empty finite (N, {len(VECTOR_NAMES)}) array, got {v.shape}")
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    v = np.clip(v, VALID_LOW, VALID_HIGH)
    space = v.copy()
    space[:, LOG_SCALED] = np.log(v[:, LOG_SCALED])
    lo, hi = space.min(axis=0), space.max(axis=0)
    pad = margin * (hi - lo)
    lo, hi = lo - pad, hi + pad
    lo[LOG_SCALED], hi[LOG_SCALED] = np.exp(lo[LOG_SCALED]), np.exp(hi[LOG_SCALED])
    return VectorBounds(tuple(np.clip(lo, VALID_LOW, VALID_HIGH)), tuple(np.clip(hi, VALID_LOW, VALID_HIGH)))


def sobol(bounds: VectorBounds, n: int, seed: int, base_name: str, *,
          base: ToolModel | None = None) -> list[Variant]:
    """A scrambled Sobol design over ``bounds`` (clamped valid): ``n`` rounded up to a power of two.

    Lengths (a1..a3, dist) are spread log-uniformly, the rest uniformly. With
    ``base`` the vectors are clamped for it (angle_centers); each is realised on
    the base's other parts by ``apply_vector``.
    """
    from scipy.stats import qmc

    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    m = max(0, math.ceil(math.log2(n)))
    unit = qmc.Sobol(d=len(VECTOR_NAMES), scramble=True, seed=seed).random_base2(m)
    low = np.clip(bounds.low, VALID_LOW, VALID_HIGH)
    high = np.clip(bounds.high, VALID_LOW, VALID_HIGH)
    low_s, high_s = low.copy(), high.copy()
    low_s[LOG_SCALED], high_s[LOG_SCALED] = np.log(low[LOG_SCALED]), np.log(high[LOG_SCALED])
    space = low_s + unit * (high_s - low_s)
    space[:, LOG_SCALED] = np.exp(space[:, LOG_SCALED])
    vectors = np.clip(space, low, high)
    return [Variant(base_name, "sobol", None, tuple(clamp_vector(v, base) if base is not None else v))
            for v in vectors]


def local_bounds(model: ToolModel, spread: Sequence[float] = LOCAL_SPREAD) -> VectorBounds:
    """Bounds around the base's own vector: lengths times and over ``spread``, the rest plus and minus it,
    clamped valid."""
    v, spread = np.asarray(model.vector, float), np.asarray(spread, float)
    low = np.where(LOG_SCALED, v / spread, v - spread)
    high = np.where(LOG_SCALED, v * spread, v + spread)
    return VectorBounds(tuple(np.clip(low, VALID_LOW, VALID_HIGH)), tuple(np.clip(high, VALID_LOW, VALID_HIGH)))


def design_variants(model: ToolModel, name: str, method: str, *, n: int = 256, steps: int = 18, seed: int = 0,
                    task: str = DEFAULT_TASK) -> list[Variant]:
    """The variants of base tool ``model`` (called ``name``) for ``task``: a one-at-a-time :func:`sweep`, or the
    base itself and a :func:`sobol` design of ``n`` over the shipped bounds (``sobol``) or over
    :func:`local_bounds` (``local``)."""
    if method == "sweep":
        designed = sweep(model, name, steps=steps)
    elif method in ("sobol", "local"):
        bounds = shipped_bounds() if method == "sobol" else local_bounds(model)
        itself = Variant(name, method, None, tuple(clamp_vector(model.vector, model)))
        designed = [itself] + [replace(v, method=method) for v in sobol(bounds, n, seed, name, base=model)]
    else:
        raise ValueError(f"method is one of {', '.join(METHODS)}, got {method!r}")
    return [replace(v, task=task) for v in designed]

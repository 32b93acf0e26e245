"""Tool variants: altered model vectors, their ids, and the designs that propose them.

Thesis 4.4.2 and Algorithm 3; ../shared/DESIGN.md "Tool model vector". A
variant is a base tool and a requested 10-vector; ``alteration.apply_vector``
realises it as a positioned tool. Designs: the thesis' one-parameter-at-a-time
``sweep``, and space-filling Sobol designs over bounds learnt from fitted
tools (``sobol``, the thesis' proposed fix for its coverage) or around the
base's own vector (``local``). SI units: metres, radians, kg.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from affordance_core.alteration import VALID_HIGH, VALID_LOW, angle_centers_limit, clamp_vector, stays_above_base
from affordance_core.model import VECTOR_INDEX, VECTOR_NAMES, ToolModel
from affordance_core import task as tasks
from affordance_core.task import DEFAULT_TASK, known_task

ID_DECIMALS = 9
"""Vector entries are rounded to this many decimals (1 nm, 1 nrad) before hashing."""

LOG_SCALED = np.array([True] * 3 + [False] * 6 + [True])
"""Entries that are positive lengths: stepped multiplicatively, sampled and padded in log space."""

METHODS = ("sweep", "sobol", "local")
"""How variants are designed: one entry at a time (``sweep``), space-filling over every tool's bounds (``sobol``)
or space-filling around the base's own vector (``local``)."""
LOCAL_SPREAD = np.array([1.5] * 3 + [0.3] * 2 + [0.3] * 2 + [math.radians(15.0)] * 2 + [1.25])
"""How far ``local`` goes each way from the base: a factor for the lengths (a1..a3 1.5, dist_centers 1.25), an
offset for the rest (e and K 0.3, angles 15 degrees). Chosen, not fitted: a change a person would call "the same
kind of tool, made otherwise" (a spoon half as broad again, a blade tilted a little)."""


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
        i = VECTOR_INDEX[name]
        low, high = float(VALID_LOW[i]), float(VALID_HIGH[i])
        if name == "angle_centers":
            high = angle_centers_limit(g, start[VECTOR_INDEX["dist_centers"]])
            low = min(start[i], _off_axis_angle(base))
        for value in _sweep_values(float(start[i]), low, high, step_sizes[name], steps):
            vector = start.copy()
            vector[i] = value
            vector = clamp_vector(vector, base)
            key = tuple(_rounded(vector))
            if key not in seen:
                seen.add(key)
                if not stays_above_base(base, vector):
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

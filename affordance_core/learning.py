"""Predictors of a task's outcome (a nail's depth by default) from the tool model: ensembles of the
thesis' small MLPs (:mod:`affordance_core.nets`, trained by Levenberg-Marquardt, thesis 4.8).

One net depends on its initial weights, so a predictor is an ensemble of nets
trained from different seeds on the same split: its prediction is the
members' mean and its uncertainty their standard deviation. Prediction is
numpy alone, so scoring never waits seconds for torch to import.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone

import numpy as np

from affordance_core.categories import depth_category
from affordance_core.errors import ToolInputError
from affordance_core.evaluation import fit_mass_thresholds, majority_category, tool_class
from affordance_core.model import COM_NAMES, INERTIA_NAMES, VECTOR_NAMES
from affordance_core.nets import HIDDEN, Net, split_indices, train_net
from affordance_core.strike import nail_travel_m
from affordance_core.task import DEFAULT_TASK, task_spec
from affordance_core.tools import BUILTIN_TOOLS

VECTOR_INPUTS = tuple(VECTOR_NAMES)
INERTIA_INPUTS = VECTOR_INPUTS + INERTIA_NAMES
MASS_INPUTS = INERTIA_INPUTS + ("mass_kg",)
SWING_INPUTS = MASS_INPUTS + COM_NAMES + ("x_offset_m",)
"""Ours also reads where the mass sits and where the tool pivots: with the moments about the centre of mass
they fix the moment about the pivot, which sets how fast the arm swings the tool."""
BLOW_INPUTS = SWING_INPUTS + ("blow_depth_m", "box_clearance_m")
"""Hammering's ours also reads the depth of the tool's ideal blow (``strike.ideal_blow``) and learns on top of
it: the swing's physics worked out by hand, the same for every family, so the nets mostly learn what the shape
costs a real blow (a miss, a glance, the box's stop) rather than relearn the arm's mechanics from each
family's shapes. The ideal blow leaves out only losses (a glance, a miss, the box's stop), so its depth is
taken as a bound and the nets learn only a cost (``offset_bounds``). It is not a strict one: a trial's arc and
effort vary about the ideal blow's means. Free to add depth, the nets added it to families they had not seen
(bottles, rolling pins) where the trials gave none; bounded was chosen by family folds
(``benchmarks/report_choice.py``). The ideal blow is stopped where a part of the tool meets the box
(``strike.box_clearance_m``, ``offset_stop``): the part that reaches into it ends the blow before the nail does,
which the nets, shown only the grasp and action parts, cannot see."""


@dataclass(frozen=True)
class PredictorSpec:
    """What a predictor learns from: which base tools' variants and which input columns."""

    name: str
    inputs: tuple[str, ...]
    bases: tuple[str, ...] | None  # None: every base in the dataset
    members: int = 10
    description: str = ""
    log_inputs: tuple[str, ...] = ()  # taken as log before standardising: sizes, moments, mass span decades
    hidden: int = HIDDEN
    log_depth: bool = False  # learn log(1 + depth in mm): the category edges 1, 5, 10 mm are near log-spaced
    category_knots: tuple[float, ...] | None = None  # learn the outcome on the category scale through these
    sorted_axes: bool = False  # a1..a3 taken thinnest first (``TaskSpec.sorted_action_axes``)
    offset: tuple[str, float] | None = None  # log_depth only: learn it less this input's depth (up to a ceiling, m)
    offset_bounds: bool = False  # with offset: its depth taken as a bound, so the nets learn only a cost
    offset_stop: str | None = None  # with offset: the input (m) its depth stops at (0 at least); nets don't read it


OURS = "MB+IM"
_OURS_SWING = PredictorSpec(OURS, SWING_INPUTS, None,
                            description="ours: every base tool (built-ins and ToolWeb), Sobol variants; 10-vector, "
                                        "inertia, mass, centre of mass and pivot X-offset; sizes and masses as logs",
                            log_inputs=("a1", "a2", "a3", "dist_centers") + INERTIA_NAMES + ("mass_kg",),
                            log_depth=True)
"""Ours as every task but hammering learns it (``task_specs``), and as hammering's did before the ideal blow."""
PREDICTOR_SPECS: dict[str, PredictorSpec] = {
    "HO": PredictorSpec("HO", VECTOR_INPUTS, ("hammer",),
                        description="thesis: hammer variants only, the 10-vector"),
    "HP+I": PredictorSpec("HP+I", INERTIA_INPUTS, ("hammer", "pencil"),
                          description="thesis: hammer and pencil variants, 10-vector + 3 principal inertia moments"),
    "HP-I": PredictorSpec("HP-I", VECTOR_INPUTS, ("hammer", "pencil"),
                          description="thesis: hammer and pencil variants, the 10-vector"),
    OURS: replace(_OURS_SWING, inputs=BLOW_INPUTS, log_inputs=_OURS_SWING.log_inputs + ("blow_depth_m",),
                  offset=("blow_depth_m", nail_travel_m()), offset_bounds=True, offset_stop="box_clearance_m",
                  description="ours: every base tool (built-ins and ToolWeb), Sobol variants; 10-vector, "
                              "inertia, mass, centre of mass, pivot X-offset, the ideal blow's depth and the "
                              "tool's clearance over the box; sizes, masses and that depth as logs; learns what "
                              "the shape costs the ideal blow (the log depth less the ideal one's, stopped by "
                              "the box or where a part meets it, at most 0; the nets do not read the clearance)"),
}
"""The thesis' three predictors and ours (multi-base, inertia and mass: MB+IM)."""


@dataclass(frozen=True, eq=False)
class Predictor:
    """A trained ensemble: its input names, scaler, nets and how it was made.

    ``predict`` takes raw inputs (m, rad, kg*m^2, kg) and gives its task's
    outcome (:attr:`task`; a nail's depth in m). ``metrics``: test-set numbers
    of the ensemble and per member; ``meta``: task, training dataset id and
    hash, rows, creation time (filled by the caller).
    """

    name: str
    inputs: tuple[str, ...]
    x_mean: np.ndarray
    x_scale: np.ndarray
    y_mean: float
    y_scale: float
    nets: tuple[Net, ...]
    metrics: Mapping[str, object] = field(default_factory=dict)
    meta: Mapping[str, object] = field(default_factory=dict)
    log_inputs: tuple[str, ...] = ()
    log_depth: bool = False
    category_knots: tuple[float, ...] | None = None
    sorted_axes: bool = False
    offset: tuple[str, float] | None = None
    """With ``log_depth``: the input whose depth (m, up to a ceiling) the nets learn the difference from."""
    offset_bounds: bool = False
    """With ``offset``: the offset's depth is taken as a bound, so each net's difference is taken as at most 0
    (the ensemble's mean and spread are then those of the bounded members)."""
    offset_stop: str | None = None
    """With ``offset``: the input (m, taken as 0 at least) at which the offset's depth stops; the nets do not
    read it (``x_mean``, ``x_scale`` and the nets' first layer span the other inputs)."""
    cost_share: float = 1.0
    """With ``offset``: the share of each net's difference taken (0: the offset's depth alone), chosen by
    family folds (:func:`choose_cost_shares`)."""

    def __post_init__(self) -> None:
        _check_offset(self.name, self.inputs, self.log_depth, self.offset, self.offset_bounds, self.offset_stop,
                      self.log_inputs, self.sorted_axes)
        if not 0.0 <= self.cost_share <= 1.0 or (self.offset is None and self.cost_share != 1.0):
            raise ValueError(f"{self.name}: a cost share is between 0 and 1, and only with an offset")
        read = len(self.inputs) - (self.offset_stop is not None)
        if len(self.x_mean) != read or len(self.x_scale) != read or any(n.w1.shape[1] != read for n in self.nets):
            raise ValueError(f"{self.name}: the scaler and the nets' first layer must span the {read} inputs the "
                             f"nets read (every input but the offset's stop)")

    @property
    def task(self) -> str:
        """The task it predicts the outcome of (hammering for one trained before there were others)."""
        return str(self.meta.get("task", DEFAULT_TASK))

    def predict_members(self, x: np.ndarray) -> np.ndarray:
        """The outcome (its task's unit: a nail's depth in m) per member and row: (members, n)."""
        if self.offset is None:
            return self._outcome(self._nets_out(x))
        return self._outcome(self.cost_share * self._nets_out(x) + self.offset_target(x))

    def predict_shares(self, x: np.ndarray, shares: Sequence[float]) -> np.ndarray:
        """The ensemble's mean outcome per share of the nets' learnt cost (``cost_share``) and row, (shares,
        n), the nets run once."""
        out, offset = self._nets_out(x), self.offset_target(x)
        return np.stack([self._outcome(share * out + offset).mean(axis=0) for share in shares])

    def _nets_out(self, x: np.ndarray) -> np.ndarray:
        """The members' targets, (members, n): with ``offset``, their differences from its (bounded at 0 with
        ``offset_bounds``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.shape[1] != len(self.inputs):
            raise ValueError(f"{self.name} takes {len(self.inputs)} inputs ({', '.join(self.inputs)}), "
                             f"got {x.shape[1]}")
        seen, names = _net_view(x, self.inputs, self.offset_stop)
        z = (_transformed(seen, names, self.log_inputs, self.sorted_axes) - self.x_mean) / self.x_scale
        out = np.stack([net.forward(z) for net in self.nets]) * self.y_scale + self.y_mean
        return np.minimum(out, 0.0) if self.offset is not None and self.offset_bounds else out

    def _outcome(self, target: np.ndarray) -> np.ndarray:
        if self.category_knots is not None:
            return from_category_scale(target, self.category_knots)
        return _depth_from_target(target) if self.log_depth else target

    def offset_target(self, x: np.ndarray) -> np.ndarray:
        """The log-depth target each member's difference is added to, per row of raw inputs (n,): the offset
        input's depth up to its ceiling and its stop (``offset``, ``offset_stop``)."""
        if self.offset is None:
            raise ValueError(f"{self.name} learns on no offset")
        return _offset_target(np.atleast_2d(np.asarray(x, dtype=float)), self.inputs, self.offset, self.offset_stop)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean outcome (its task's unit) and the ensemble's standard deviation per row."""
        members = self.predict_members(x)
        return members.mean(axis=0), members.std(axis=0)

    def predict_named(self, rows: Sequence[Mapping[str, float]]) -> tuple[np.ndarray, np.ndarray]:
        """``predict`` on rows given as mappings from input name to value."""
        return self.predict(np.array([[float(row[name]) for name in self.inputs] for row in rows]))

    def to_dict(self) -> dict:
        knots = {} if self.category_knots is None else {"category_knots": list(self.category_knots)}
        axes = {"sorted_axes": True} if self.sorted_axes else {}
        extras = ({"bounds": True} if self.offset_bounds else {}) | \
            ({"stop": self.offset_stop} if self.offset_stop is not None else {}) | \
            ({"share": self.cost_share} if self.cost_share != 1.0 else {})
        offset = {} if self.offset is None else {"offset": {"input": self.offset[0], "ceiling": self.offset[1],
                                                            **extras}}
        return {"name": self.name, "inputs": list(self.inputs), "log_inputs": list(self.log_inputs),
                "log_depth": self.log_depth, **knots, **axes, **offset,
                "scaler": {"x_mean": self.x_mean.tolist(), "x_scale": self.x_scale.tolist(),
                           "y_mean": self.y_mean, "y_scale": self.y_scale},
                "nets": [{"w1": n.w1.tolist(), "b1": n.b1.tolist(), "w2": n.w2.tolist(), "b2": n.b2}
                         for n in self.nets],
                "metrics": dict(self.metrics), "meta": dict(self.meta)}

    @classmethod
    def from_dict(cls, data: Mapping) -> "Predictor":
        """The inverse of ``to_dict``; a malformed mapping raises ``KeyError``/``ValueError``."""
        scaler = data["scaler"]
        inputs = tuple(data["inputs"])
        # widths are checked against the inputs the nets read (every input but the offset's stop) on construction
        nets = tuple(Net(np.atleast_2d(np.array(n["w1"], dtype=float)),
                         np.array(n["b1"], dtype=float).reshape(-1),
                         np.array(n["w2"], dtype=float).reshape(-1), float(n["b2"])) for n in data["nets"])
        if any(not (len(n.b1) == len(n.w2) == len(n.w1)) for n in nets):
            raise ValueError("hidden layer sizes disagree")
        log_inputs = tuple(data.get("log_inputs", ()))
        if set(log_inputs) - set(inputs):
            raise ValueError("log_inputs must be inputs")
        if not all(isinstance(name, str) for name in inputs) or len(set(inputs)) != len(inputs):
            raise ValueError("inputs must be distinct names")
        if not isinstance(data.get("log_depth", False), bool):
            raise ValueError("log_depth must be true or false")
        sorted_axes = data.get("sorted_axes", False)
        if not isinstance(sorted_axes, bool) or (sorted_axes and not set(AXES) <= set(inputs)):
            raise ValueError(f"sorted_axes must be true or false, and true only with inputs {', '.join(AXES)}")
        knots = data.get("category_knots")
        if knots is not None:
            knots = _checked_knots(knots)
            if data.get("log_depth", False):
                raise ValueError("a predictor learns on the category scale or log depths, not both")
        offset = data.get("offset")
        if offset is not None:
            ceiling = offset.get("ceiling") if isinstance(offset, Mapping) else None
            if not (isinstance(offset, Mapping) and offset.get("input") in inputs and data.get("log_depth", False)
                    and not isinstance(ceiling, bool)
                    and isinstance(ceiling, (int, float)) and 0 < ceiling < float("inf")
                    and isinstance(offset.get("bounds", False), bool)):
                raise ValueError("offset must name an input and a positive ceiling, on log depths (bounds: "
                                 "true or false)")
        offset_bounds, offset_stop, cost_share = False, None, 1.0
        if offset is not None:
            offset_bounds, offset_stop = bool(offset.get("bounds", False)), offset.get("stop")
            cost_share = offset.get("share", 1.0)
            if isinstance(cost_share, bool) or not isinstance(cost_share, (int, float)):
                raise ValueError("an offset's share must be a number from 0 to 1")
            offset = (str(offset["input"]), float(offset["ceiling"]))
        numbers = [np.asarray(scaler["x_mean"], float), np.asarray(scaler["x_scale"], float),
                   np.asarray([scaler["y_mean"], scaler["y_scale"]], float)]
        numbers += [a for n in nets for a in (n.w1, n.b1, n.w2, np.asarray([n.b2]))]
        if not all(np.isfinite(a).all() for a in numbers) or not (np.asarray(scaler["x_scale"], float) > 0).all() \
                or not float(scaler["y_scale"]) > 0:
            raise ValueError("weights and scaler must be finite, scales positive")
        if not nets:
            raise ValueError("a predictor needs at least one net")
        return cls(name=str(data["name"]), inputs=inputs,
                   x_mean=np.array(scaler["x_mean"], dtype=float).reshape(-1),
                   x_scale=np.array(scaler["x_scale"], dtype=float).reshape(-1),
                   y_mean=float(scaler["y_mean"]), y_scale=float(scaler["y_scale"]), nets=nets,
                   metrics=dict(data.get("metrics", {})), meta=dict(data.get("meta", {})), log_inputs=log_inputs,
                   log_depth=bool(data.get("log_depth", False)), category_knots=knots, sorted_axes=sorted_axes,
                   offset=offset, offset_bounds=offset_bounds, offset_stop=offset_stop,
                   cost_share=float(cost_share))


_LOG_FLOOR = 1e-12


def _target_from_depth(depth_m: np.ndarray) -> np.ndarray:
    """log(1 + depth in mm), with depths below zero taken as zero."""
    return np.log1p(1e3 * np.maximum(depth_m, 0.0))


def _depth_from_target(target: np.ndarray) -> np.ndarray:
    return np.expm1(target) / 1e3


def _offset_target(x: np.ndarray, inputs: Sequence[str], offset: tuple[str, float],
                   stop: str | None = None) -> np.ndarray:
    """The log-depth target of the offset input's depth (m), up to its ceiling and, with ``stop``, up to that
    input's value (m), per row of ``x``."""
    x = np.asarray(x, float)
    name, ceiling = offset
    depth = np.minimum(x[:, list(inputs).index(name)], ceiling)
    if stop is not None:
        depth = np.minimum(depth, x[:, list(inputs).index(stop)])
    return _target_from_depth(depth)


def _net_view(x: np.ndarray, inputs: Sequence[str], stop: str | None) -> tuple[np.ndarray, tuple[str, ...]]:
    """The columns of ``x`` the nets read, and their names: every input but the offset's stop, which only
    stops the offset's depth (the nets, bounded, could only take depth away with it)."""
    if stop is None:
        return x, tuple(inputs)
    keep = [i for i, name in enumerate(inputs) if name != stop]
    return np.asarray(x, float)[:, keep], tuple(inputs[i] for i in keep)


def _check_offset(name: str, inputs: Sequence[str], log_depth: bool, offset: tuple[str, float] | None,
                  bounds: bool, stop: str | None, log_inputs: Sequence[str] = (), sorted_axes: bool = False) -> None:
    if offset is not None and (not log_depth or offset[0] not in inputs):
        raise ValueError(f"{name}: an offset is an input's depth, learnt on log depths")
    if (bounds or stop is not None) and offset is None:
        raise ValueError(f"{name}: offset_bounds and offset_stop need an offset")
    if stop is not None and (stop not in inputs or stop == offset[0]):
        raise ValueError(f"{name}: the offset's stop {stop} is not an input other than its depth")
    if stop is not None and (stop in log_inputs or (sorted_axes and stop in AXES)):
        raise ValueError(f"{name}: the offset's stop {stop} is read by no net, so it is neither a log input "
                         f"nor a sorted axis")


CATEGORY_SCALE = np.array([0.5, 1.5, 2.5, 3.5, 4.5])
"""Where a task's ``category_knots`` land on the category scale: category k spans k - 0.5 to k + 0.5."""


def _checked_knots(knots) -> tuple[float, ...]:
    if not isinstance(knots, (list, tuple)) or len(knots) != len(CATEGORY_SCALE):
        raise ValueError(f"category_knots must be a list of {len(CATEGORY_SCALE)} increasing finite numbers")
    values = tuple(float(k) for k in knots)
    if not np.all(np.isfinite(values)) or np.any(np.diff(values) <= 0):
        raise ValueError(f"category_knots must be {len(CATEGORY_SCALE)} increasing finite numbers")
    return values


def to_category_scale(outcome: np.ndarray, knots: Sequence[float]) -> np.ndarray:
    """An outcome on the category scale: piecewise linear through ``knots`` (the foot of category 1, the three
    edges, the top of category 4) onto ``CATEGORY_SCALE``, and on with the end segments' slopes beyond."""
    return _piecewise(np.asarray(outcome, float), np.asarray(knots, float), CATEGORY_SCALE)


def from_category_scale(value: np.ndarray, knots: Sequence[float]) -> np.ndarray:
    """The inverse of :func:`to_category_scale`."""
    return _piecewise(np.asarray(value, float), CATEGORY_SCALE, np.asarray(knots, float))


def _piecewise(x: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    inside = np.interp(x, xs, ys)
    below = ys[0] + (x - xs[0]) * (ys[1] - ys[0]) / (xs[1] - xs[0])
    above = ys[-1] + (x - xs[-1]) * (ys[-1] - ys[-2]) / (xs[-1] - xs[-2])
    return np.where(x < xs[0], below, np.where(x > xs[-1], above, inside))


AXES = ("a1", "a2", "a3")
"""The action part's semi-axes (m) among the inputs, which ``sorted_axes`` takes thinnest first."""


def _transformed(x: np.ndarray, inputs: Sequence[str], log_inputs: Sequence[str], sorted_axes: bool = False
                 ) -> np.ndarray:
    """``x`` with, if ``sorted_axes``, the :data:`AXES` columns sorted ascending in each row, then the
    ``log_inputs`` columns replaced by their natural log (floored at 1e-12)."""
    if not log_inputs and not sorted_axes:
        return x
    x = np.array(x, dtype=float)
    if sorted_axes:
        cols = [inputs.index(name) for name in AXES]
        x[:, cols] = np.sort(x[:, cols], axis=1)
    cols = [inputs.index(name) for name in log_inputs]
    x[:, cols] = np.log(np.maximum(x[:, cols], _LOG_FLOOR))
    return x


def regression_metrics(y_true: np.ndarray, y_pred: np.ndarray, category: Callable[[float], int] = depth_category,
                       unit: str = "m") -> dict[str, float]:
    """RMSE (``rmse_<unit>``: a nail depth's ``rmse_m``), R^2 and exact / within-one agreement of the outcome's
    ``category``."""
    y_true, y_pred = np.asarray(y_true, float), np.asarray(y_pred, float)
    rmse = f"rmse_{unit}"
    if len(y_true) == 0:
        return {rmse: float("nan"), "r2": float("nan"), "category_exact": float("nan"),
                "category_within_one": float("nan")}
    residual = y_pred - y_true
    spread = float(np.sum((y_true - y_true.mean()) ** 2))
    cat_true = np.array([category(float(d)) for d in y_true])
    cat_pred = np.array([category(float(d)) for d in y_pred])
    return {rmse: float(np.sqrt(np.mean(residual ** 2))),
            "r2": float(1 - np.sum(residual ** 2) / spread) if spread > 0 else float("nan"),
            "category_exact": float(np.mean(cat_true == cat_pred)),
            "category_within_one": float(np.mean(np.abs(cat_true - cat_pred) <= 1))}


def train_predictor(name: str, inputs: Sequence[str], x: np.ndarray, y: np.ndarray, *, members: int = 10,
                    split_seed: int = 0, meta: Mapping[str, object] | None = None,
                    log_inputs: Sequence[str] = (), hidden: int = HIDDEN, log_depth: bool = False,
                    category: Callable[[float], int] = depth_category, unit: str = "m",
                    category_knots: Sequence[float] | None = None, sorted_axes: bool = False,
                    offset: tuple[str, float] | None = None, offset_bounds: bool = False,
                    offset_stop: str | None = None) -> Predictor:
    """An ensemble of ``members`` nets of ``hidden`` units on one seeded 70/15/15 split of (x, outcome): a
    nail's depth in m by default, else a task's outcome in ``unit``, graded by ``category``.

    Inputs (the ``log_inputs`` as logs) are standardised on the training rows
    (constant columns get scale 1); so is the target, the outcome or, with
    ``log_depth``, log(1 + depth in mm), or with ``category_knots`` the outcome on the category scale
    (:func:`to_category_scale`); with ``offset`` (an input and a ceiling, m; log depths only) the log depth less
    that input's, so the nets learn the difference from a depth worked out by hand (``strike.ideal_blow``),
    and with ``offset_bounds`` only a cost (differences above 0 taken as 0, in training and prediction),
    with ``offset_stop`` that depth stopped at another input's value (m: ``strike.box_clearance_m``), which the
    nets do not read;
    with ``sorted_axes`` the semi-axes a1..a3 are taken thinnest first. Metrics:
    the ensemble's and each member's RMSE, R^2 and category
    agreement on the test rows, none of which any member saw.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim != 2 or x.shape[1] != len(inputs) or len(x) != len(y):
        raise ValueError(f"x must be (n, {len(inputs)}) beside n outcomes, got {x.shape} and {y.shape}")
    if len(x) < 20:
        raise ValueError(f"{name}: {len(x)} rows are too few to train on (need at least 20)")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError(f"{name}: the training rows hold NaN or infinite values")
    inputs, log_inputs = tuple(inputs), tuple(log_inputs)
    if set(log_inputs) - set(inputs):
        raise ValueError(f"{name}: log inputs {sorted(set(log_inputs) - set(inputs))} are not inputs")
    if sorted_axes and not set(AXES) <= set(inputs):
        raise ValueError(f"{name}: sorted_axes needs the inputs {', '.join(AXES)}")
    train, val, test = split_indices(len(x), split_seed)
    _check_offset(name, inputs, log_depth, offset, offset_bounds, offset_stop, log_inputs, sorted_axes)
    seen, names = _net_view(x, inputs, offset_stop)
    xl = _transformed(seen, names, log_inputs, sorted_axes)
    x_mean, x_scale = xl[train].mean(axis=0), xl[train].std(axis=0)
    x_scale = np.where(x_scale > 1e-12, x_scale, 1.0)
    knots = None if category_knots is None else _checked_knots(tuple(category_knots))
    if knots is not None and log_depth:
        raise ValueError(f"{name}: learn on the category scale or log depths, not both")
    target = to_category_scale(y, knots) if knots is not None else _target_from_depth(y) if log_depth else y
    if offset is not None:
        target = target - _offset_target(x, inputs, offset, offset_stop)
        if offset_bounds:
            target = np.minimum(target, 0.0)
    y_mean, y_scale = float(target[train].mean()), float(target[train].std()) or 1.0
    z, t = (xl - x_mean) / x_scale, (target - y_mean) / y_scale
    import torch

    torch.set_num_threads(1)  # tiny solves: threads only add overhead, and callers parallelise by predictor
    nets, runs = [], []
    for member in range(members):
        net, run = train_net(z[train], t[train], z[val], t[val], seed=member, hidden=hidden)
        nets.append(net)
        runs.append(run)
    predictor = Predictor(name, inputs, x_mean, x_scale, y_mean, y_scale, tuple(nets), log_inputs=log_inputs,
                          log_depth=log_depth, category_knots=knots, sorted_axes=sorted_axes, offset=offset,
                          offset_bounds=offset_bounds, offset_stop=offset_stop)
    members_pred = predictor.predict_members(x[test])
    member_metrics = [regression_metrics(y[test], p, category, unit) for p in members_pred]
    metrics = {"rows": {"train": int(len(train)), "validation": int(len(val)), "test": int(len(test))},
               "test": regression_metrics(y[test], members_pred.mean(axis=0), category, unit),
               "test_members_mean": {k: float(np.mean([m[k] for m in member_metrics])) for k in member_metrics[0]},
               "test_members_std": {k: float(np.std([m[k] for m in member_metrics])) for k in member_metrics[0]},
               "epochs": [r["epochs"] for r in runs], "stops": [r["stop"] for r in runs]}
    return Predictor(name, inputs, x_mean, x_scale, y_mean, y_scale, tuple(nets), metrics, dict(meta or {}),
                     log_inputs, log_depth, knots, sorted_axes, offset, offset_bounds, offset_stop)


def table_hash(columns: Mapping[str, Sequence]) -> str:
    """16 hex chars over the training columns' values, so a predictor names the exact data it saw."""
    h = hashlib.sha256()
    for name in sorted(columns):
        h.update(name.encode())
        h.update(np.asarray(columns[name]).tobytes() if not isinstance(columns[name][0], str)
                 else "\n".join(columns[name]).encode())
    return h.hexdigest()[:16]


# ---------------------------------------------------------------- from dataset rows
MIN_TRAINING_ROWS = 20


def training_rows(table, spec: PredictorSpec, held_out_classes: tuple[str, ...] = ()):
    """The spec's inputs, outcomes (the variants' scores, the task's unit), masses (kg) and bases from a dataset table
    (``pyarrow.Table``).

    Only the spec's bases are kept, less the held-out ones: a base is held out
    when its tool class (``evaluation.tool_class``) is in ``held_out_classes``
    (``evaluation.class_folds`` puts near-synonyms in together) and it is not
    a built-in, so a tool is never scored by a predictor that saw variants of
    its own family's ToolWeb tools.
    """
    bases = table.column("base").to_pylist()
    keep = np.array([(spec.bases is None or base in spec.bases)
                     and (base in BUILTIN_TOOLS or tool_class(base) not in held_out_classes) for base in bases])
    table = table.filter(keep) if len(bases) else table
    x = np.column_stack([table.column(name).to_numpy(zero_copy_only=False) for name in spec.inputs]) \
        if table.num_rows else np.zeros((0, len(spec.inputs)))
    y = table.column("outcome").to_numpy(zero_copy_only=False) if table.num_rows else np.zeros(0)
    mass = table.column("mass_kg").to_numpy(zero_copy_only=False) if table.num_rows else np.zeros(0)
    finite = np.isfinite(x).all(axis=1) & np.isfinite(y) & np.isfinite(mass)
    bases = np.array(table.column("base").to_pylist(), dtype=object)
    return x[finite], y[finite], mass[finite], sorted(set(bases[finite]))


def baselines(outcomes: np.ndarray, mass_kg: np.ndarray, category: Callable[[float], int] = depth_category) -> dict:
    """The majority category and mass-only thresholds (kg) of the training rows, for evaluation's baselines."""
    categories = [category(float(d)) for d in outcomes]
    return {"majority_category": majority_category(categories),
            "mass_thresholds_kg": fit_mass_thresholds(mass_kg, categories)}


def table_task(table, where: str) -> str:
    """The task whose rows a dataset table holds (hammering's when it holds none); more than one is bad input
    naming ``where``."""
    tasks = sorted(set(table.column("task").to_pylist()))
    if len(tasks) > 1:
        raise ToolInputError(where, f"holds rows of several tasks ({', '.join(tasks)}); a predictor learns one")
    return tasks[0] if tasks else DEFAULT_TASK


CANONICAL_TOOLS = {"lifting_pancake": ("spatula", "S"), "scooping_grains": ("ladle", "L")}
"""A task's canonical built-in tool, the thesis' hammer for it, and the letter that names its thesis-style
predictors (SO, SP+I, SP-I: spatula only, spatula and pencil; LO, LP+I, LP-I for the ladle); the pencil is every
task's poor tool."""


def task_specs(task: str) -> dict[str, PredictorSpec]:
    """The predictors a task trains: hammering's are the thesis' three and ours; another task's are the
    thesis' three on its canonical tool (``CANONICAL_TOOLS``; H for its letter, the hammer for its tool) and
    ours; the thesis-style three learn the outcome as it is, ours on the category scale of the task's
    ``category_knots`` (a log of 1 + mm suits nail depths only)."""
    if task == DEFAULT_TASK:
        return PREDICTOR_SPECS
    specs = {}
    if task in CANONICAL_TOOLS:
        tool, letter = CANONICAL_TOOLS[task]
        for spec in PREDICTOR_SPECS.values():
            if spec.bases:
                name = letter + spec.name.removeprefix("H")
                bases = tuple(tool if b == "hammer" else b for b in spec.bases)
                specs[name] = replace(spec, name=name, bases=bases, description=spec.description.replace(
                    "thesis:", f"thesis-style, {task}:").replace("hammer", tool))
    specs[OURS] = replace(_OURS_SWING, log_depth=False, category_knots=task_spec(task).category_knots,
                          sorted_axes=task_spec(task).sorted_action_axes,
                          description=_OURS_SWING.description.replace("ours:", f"ours, {task}:"))
    return specs


def train_from_table(registered: str, spec: PredictorSpec, table, *, dataset: str, where: str, members: int = 0,
                     held_out_classes: tuple[str, ...] = (), meta: Mapping[str, object] | None = None) -> Predictor:
    """Predictor ``spec`` trained on a dataset table's rows (:func:`training_rows`) for the table's task,
    named ``registered``, with ``members`` nets (0: the spec's), its task, training data, bases and
    baselines in its meta (with ``meta``'s entries); too few usable rows are bad input naming ``where``."""
    from affordance_core.task import get_task

    task = get_task(table_task(table, where))
    x, y, mass, bases = training_rows(table, spec, held_out_classes)
    if len(x) < MIN_TRAINING_ROWS:
        raise ToolInputError(where, f"{len(x)} usable rows for {spec.name} (bases "
                             f"{', '.join(spec.bases) if spec.bases else 'any'}); generate them first")
    columns = {n: x[:, i] for i, n in enumerate(spec.inputs)} | {"outcome": y}
    meta = {"task": task.name, "unit": task.unit, "dataset": dataset, "dataset_hash": table_hash(columns),
            "rows": int(len(x)), "bases": bases, "held_out_classes": list(held_out_classes), **(meta or {}),
            "description": spec.description, "baselines": baselines(y, mass, task.category),
            "created_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    return train_predictor(registered, spec.inputs, x, y, members=members or spec.members, meta=meta,
                           log_inputs=spec.log_inputs, hidden=spec.hidden, log_depth=spec.log_depth,
                           category=task.category, unit=task.unit, category_knots=spec.category_knots,
                           sorted_axes=spec.sorted_axes, offset=spec.offset, offset_bounds=spec.offset_bounds,
                           offset_stop=spec.offset_stop)


COST_SHARES = (0.0, 0.25, 0.5, 0.75, 1.0)
"""The shares of the nets' learnt cost :func:`choose_cost_shares` chooses among."""


def held_out_agreement(fold: Predictor, table, where: str = "dataset") -> np.ndarray:
    """Per share in ``COST_SHARES``: how many of the rows of a fold ensemble's held-out families (its meta's
    ``held_out_classes``; built-ins are in every fold, so never held out) it puts in their category, and of
    how many rows; (shares, 2)."""
    from affordance_core.task import get_task

    classes = set(fold.meta.get("held_out_classes", ()))
    bases = table.column("base").to_pylist()
    keep = np.array([base not in BUILTIN_TOOLS and tool_class(base) in classes for base in bases], dtype=bool)
    rows = table.filter(keep) if len(bases) else table
    x = np.column_stack([rows.column(name).to_numpy(zero_copy_only=False) for name in fold.inputs]) \
        if rows.num_rows else np.zeros((0, len(fold.inputs)))
    y = rows.column("outcome").to_numpy(zero_copy_only=False) if rows.num_rows else np.zeros(0)
    usable = np.isfinite(x).all(axis=1) & np.isfinite(y)
    x, y = x[usable], y[usable]
    category = get_task(table_task(table, where)).category
    truth = np.array([category(float(v)) for v in y])
    counts = np.zeros((len(COST_SHARES), 2))
    for i, depth in enumerate(fold.predict_shares(x, COST_SHARES) if len(x) else np.zeros((len(COST_SHARES), 0))):
        counts[i] = (np.sum(np.array([category(float(d)) for d in depth]) == truth), len(truth))
    return counts


def choose_cost_shares(folds: Sequence[Predictor], table,
                       where: str = "dataset") -> tuple[float, list[float], dict[str, float | None]]:
    """The share of the nets' learnt cost (``Predictor.cost_share``) that puts most held-out rows in their
    category, summed over the fold ensembles (:func:`held_out_agreement`; among equals the larger); per
    fold the share chosen on the other folds' held-out rows alone, so a fold judges its families with a
    share they did not choose; and per share, the held-out rows' agreement (None without any)."""
    counts = [held_out_agreement(fold, table, where) for fold in folds]
    total = np.sum(counts, axis=0)

    def best(c: np.ndarray) -> float:
        rate = c[:, 0] / np.maximum(c[:, 1], 1.0)
        return COST_SHARES[max(range(len(COST_SHARES)), key=lambda i: (round(float(rate[i]), 12), i))]

    rates = {f"{share:g}": float(c[0] / c[1]) if c[1] else None for share, c in zip(COST_SHARES, total)}
    return best(total), [best(total - c) for c in counts], rates

"""A trained predictor of a task's outcome (a nail's depth by default) from the tool model: an ensemble of
the thesis' small MLPs (:mod:`affordance_core.nets`), its scaler and how its target is formed, and its file form.

One net depends on its initial weights, so a predictor is an ensemble of nets
trained from different seeds on the same split: its prediction is the
members' mean and its uncertainty their standard deviation. Prediction is
numpy alone, so scoring never waits seconds for torch to import; training is
:mod:`affordance_core.learning`'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from affordance_core.nets import Net
from affordance_core.task import DEFAULT_TASK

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
    family folds (``learning.choose_cost_shares``)."""
    log1p_inputs: tuple[str, ...] = ()
    """Inputs taken as log(1 + x) before standardising: counts that are 0 for many tools (a closed part's
    capacity) and span decades for the rest."""

    def __post_init__(self) -> None:
        check_offset(self.name, self.inputs, self.log_depth, self.offset, self.offset_bounds, self.offset_stop,
                      self.log_inputs, self.sorted_axes)
        check_log1p(self.name, self.inputs, self.log_inputs, self.log1p_inputs, self.offset_stop)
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
        seen, names = net_view(x, self.inputs, self.offset_stop)
        z = (transformed_inputs(seen, names, self.log_inputs, self.sorted_axes, self.log1p_inputs)
             - self.x_mean) / self.x_scale
        out = np.stack([net.forward(z) for net in self.nets]) * self.y_scale + self.y_mean
        return np.minimum(out, 0.0) if self.offset is not None and self.offset_bounds else out

    def _outcome(self, target: np.ndarray) -> np.ndarray:
        if self.category_knots is not None:
            return from_category_scale(target, self.category_knots)
        return depth_from_target(target) if self.log_depth else target

    def offset_target(self, x: np.ndarray) -> np.ndarray:
        """The log-depth target each member's difference is added to, per row of raw inputs (n,): the offset
        input's depth up to its ceiling and its stop (``offset``, ``offset_stop``)."""
        if self.offset is None:
            raise ValueError(f"{self.name} learns on no offset")
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return offset_depth_target(x, self.inputs, self.offset, self.offset_stop)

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
        log1p = {"log1p_inputs": list(self.log1p_inputs)} if self.log1p_inputs else {}
        extras = ({"bounds": True} if self.offset_bounds else {}) | \
            ({"stop": self.offset_stop} if self.offset_stop is not None else {}) | \
            ({"share": self.cost_share} if self.cost_share != 1.0 else {})
        offset = {} if self.offset is None else {"offset": {"input": self.offset[0], "ceiling": self.offset[1],
                                                            **extras}}
        return {"name": self.name, "inputs": list(self.inputs), "log_inputs": list(self.log_inputs),
                "log_depth": self.log_depth, **log1p, **knots, **axes, **offset,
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
        log1p_inputs = tuple(data.get("log1p_inputs", ()))  # checked as any predictor's (check_log1p)
        if not isinstance(data.get("log_depth", False), bool):
            raise ValueError("log_depth must be true or false")
        sorted_axes = data.get("sorted_axes", False)
        if not isinstance(sorted_axes, bool) or (sorted_axes and not set(AXES) <= set(inputs)):
            raise ValueError(f"sorted_axes must be true or false, and true only with inputs {', '.join(AXES)}")
        knots = data.get("category_knots")
        if knots is not None:
            knots = checked_knots(knots)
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
                   cost_share=float(cost_share), log1p_inputs=log1p_inputs)


_LOG_FLOOR = 1e-12


def depth_target(depth_m: np.ndarray) -> np.ndarray:
    """log(1 + depth in mm), with depths below zero taken as zero."""
    return np.log1p(1e3 * np.maximum(depth_m, 0.0))


def depth_from_target(target: np.ndarray) -> np.ndarray:
    return np.expm1(target) / 1e3


def offset_depth_target(x: np.ndarray, inputs: Sequence[str], offset: tuple[str, float],
                   stop: str | None = None) -> np.ndarray:
    """The log-depth target of the offset input's depth (m), up to its ceiling and, with ``stop``, up to that
    input's value (m), per row of ``x``."""
    x = np.asarray(x, float)
    name, ceiling = offset
    depth = np.minimum(x[:, list(inputs).index(name)], ceiling)
    if stop is not None:
        depth = np.minimum(depth, x[:, list(inputs).index(stop)])
    return depth_target(depth)


def net_view(x: np.ndarray, inputs: Sequence[str], stop: str | None) -> tuple[np.ndarray, tuple[str, ...]]:
    """The columns of ``x`` the nets read, and their names: every input but the offset's stop, which only
    stops the offset's depth (the nets, bounded, could only take depth away with it)."""
    if stop is None:
        return x, tuple(inputs)
    keep = [i for i, name in enumerate(inputs) if name != stop]
    return np.asarray(x, float)[:, keep], tuple(inputs[i] for i in keep)


def check_offset(name: str, inputs: Sequence[str], log_depth: bool, offset: tuple[str, float] | None,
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


def check_log1p(name: str, inputs: Sequence[str], log_inputs: Sequence[str], log1p_inputs: Sequence[str],
                stop: str | None = None) -> None:
    if set(log1p_inputs) - set(inputs) or set(log1p_inputs) & set(log_inputs) or stop in log1p_inputs:
        raise ValueError(f"{name}: log1p inputs {', '.join(log1p_inputs)} must be inputs the nets read, none of "
                         f"them a log input")


CATEGORY_SCALE = np.array([0.5, 1.5, 2.5, 3.5, 4.5])
"""Where a task's ``category_knots`` land on the category scale: category k spans k - 0.5 to k + 0.5."""


def checked_knots(knots) -> tuple[float, ...]:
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


def transformed_inputs(x: np.ndarray, inputs: Sequence[str], log_inputs: Sequence[str], sorted_axes: bool = False,
                       log1p_inputs: Sequence[str] = ()) -> np.ndarray:
    """``x`` with, if ``sorted_axes``, the :data:`AXES` columns sorted ascending in each row, then the
    ``log_inputs`` columns replaced by their natural log (floored at 1e-12) and the ``log1p_inputs`` by
    log(1 + x) (x floored at 0)."""
    if not log_inputs and not sorted_axes and not log1p_inputs:
        return x
    x = np.array(x, dtype=float)
    if sorted_axes:
        cols = [inputs.index(name) for name in AXES]
        x[:, cols] = np.sort(x[:, cols], axis=1)
    cols = [inputs.index(name) for name in log_inputs]
    x[:, cols] = np.log(np.maximum(x[:, cols], _LOG_FLOOR))
    cols = [inputs.index(name) for name in log1p_inputs]
    x[:, cols] = np.log1p(np.maximum(x[:, cols], 0.0))
    return x

"""Training a task's predictors (:class:`~affordance_core.predictor.Predictor`): what each learns from
(``PredictorSpec``), ensembles of the thesis' small MLPs trained by Levenberg-Marquardt (thesis 4.8) on a
dataset's rows, and MB+IM's share of its learnt cost chosen by family folds.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone

import numpy as np

from affordance_core.categories import depth_category
from affordance_core.errors import ToolInputError
from affordance_core.evaluation import fit_mass_thresholds, majority_category, tool_class
from affordance_core.model import COM_NAMES, INERTIA_NAMES, VECTOR_NAMES
from affordance_core.nets import HIDDEN, split_indices, train_net
from affordance_core.predictor import (AXES, Predictor, check_log1p, check_offset, checked_knots, depth_target,
                                        net_view, offset_depth_target, to_category_scale, transformed_inputs)
from affordance_core.rows import features_version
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
    log1p_inputs: tuple[str, ...] = ()  # taken as log(1 + x): counts that are 0 for many tools


OURS = "MB+IM"
_OURS_SWING = PredictorSpec(OURS, SWING_INPUTS, None,
                            description="ours: every base tool (built-ins and ToolWeb), Sobol variants; 10-vector, "
                                        "inertia, mass, centre of mass and pivot X-offset; sizes and masses as logs",
                            log_inputs=("a1", "a2", "a3", "dist_centers") + INERTIA_NAMES + ("mass_kg",),
                            log_depth=True)
"""Ours as every task but hammering learns it (``task_specs``), and as hammering's did before the ideal blow."""
TASK_INPUTS = {"scooping_grains": ("scoop_grains",)}
"""What ours reads for a task beside the swing's inputs, each taken as log(1 + x). Scooping's: the grains its
ideal scoop carries out of the box (``scoop.ideal_scoop_grains``), as hammering's reads its ideal blow. A
superquadric's vector is the same for a bowl and a ball, so without it ours cannot tell an open part from a closed
one (docs/tasks.md)."""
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
                    offset_stop: str | None = None, log1p_inputs: Sequence[str] = ()) -> Predictor:
    """An ensemble of ``members`` nets of ``hidden`` units on one seeded 70/15/15 split of (x, outcome): a
    nail's depth in m by default, else a task's outcome in ``unit``, graded by ``category``.

    Inputs (the ``log_inputs`` as logs, the ``log1p_inputs`` as log(1 + x)) are standardised on the training rows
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
    inputs, log_inputs, log1p_inputs = tuple(inputs), tuple(log_inputs), tuple(log1p_inputs)
    if set(log_inputs) - set(inputs):
        raise ValueError(f"{name}: log inputs {sorted(set(log_inputs) - set(inputs))} are not inputs")
    if sorted_axes and not set(AXES) <= set(inputs):
        raise ValueError(f"{name}: sorted_axes needs the inputs {', '.join(AXES)}")
    train, val, test = split_indices(len(x), split_seed)
    check_offset(name, inputs, log_depth, offset, offset_bounds, offset_stop, log_inputs, sorted_axes)
    check_log1p(name, inputs, log_inputs, log1p_inputs, offset_stop)
    seen, names = net_view(x, inputs, offset_stop)
    xl = transformed_inputs(seen, names, log_inputs, sorted_axes, log1p_inputs)
    x_mean, x_scale = xl[train].mean(axis=0), xl[train].std(axis=0)
    x_scale = np.where(x_scale > 1e-12, x_scale, 1.0)
    knots = None if category_knots is None else checked_knots(tuple(category_knots))
    if knots is not None and log_depth:
        raise ValueError(f"{name}: learn on the category scale or log depths, not both")
    target = to_category_scale(y, knots) if knots is not None else depth_target(y) if log_depth else y
    if offset is not None:
        target = target - offset_depth_target(x, inputs, offset, offset_stop)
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
                          offset_bounds=offset_bounds, offset_stop=offset_stop, log1p_inputs=log1p_inputs)
    members_pred = predictor.predict_members(x[test])
    member_metrics = [regression_metrics(y[test], p, category, unit) for p in members_pred]
    metrics = {"rows": {"train": int(len(train)), "validation": int(len(val)), "test": int(len(test))},
               "test": regression_metrics(y[test], members_pred.mean(axis=0), category, unit),
               "test_members_mean": {k: float(np.mean([m[k] for m in member_metrics])) for k in member_metrics[0]},
               "test_members_std": {k: float(np.std([m[k] for m in member_metrics])) for k in member_metrics[0]},
               "epochs": [r["epochs"] for r in runs], "stops": [r["stop"] for r in runs]}
    return Predictor(name, inputs, x_mean, x_scale, y_mean, y_scale, tuple(nets), metrics, dict(meta or {}),
                     log_inputs, log_depth, knots, sorted_axes, offset, offset_bounds, offset_stop,
                     log1p_inputs=log1p_inputs)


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
    extra = TASK_INPUTS.get(task, ())
    described = _OURS_SWING.description.replace("ours:", f"ours, {task}:")
    if extra:
        described = described.replace("; sizes", f", {', '.join(extra)} (as log(1 + x)); sizes")
    specs[OURS] = replace(_OURS_SWING, inputs=_OURS_SWING.inputs + extra, log1p_inputs=extra, log_depth=False,
                          category_knots=task_spec(task).category_knots,
                          sorted_axes=task_spec(task).sorted_action_axes, description=described)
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
    meta = {"task": task.name, "unit": task.unit, "features_version": features_version(task.name), "dataset": dataset,
            "dataset_hash": table_hash(columns),
            "rows": int(len(x)), "bases": bases, "held_out_classes": list(held_out_classes), **(meta or {}),
            "description": spec.description, "baselines": baselines(y, mass, task.category),
            "created_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    return train_predictor(registered, spec.inputs, x, y, members=members or spec.members, meta=meta,
                           log_inputs=spec.log_inputs, hidden=spec.hidden, log_depth=spec.log_depth,
                           category=task.category, unit=task.unit, category_knots=spec.category_knots,
                           sorted_axes=spec.sorted_axes, offset=spec.offset, offset_bounds=spec.offset_bounds,
                           offset_stop=spec.offset_stop, log1p_inputs=spec.log1p_inputs)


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


def with_cost_shares(group: Sequence[Predictor], table, where: str, chosen_by: str) -> list[Predictor]:
    """An ensemble (``group[0]``) and its fold ensembles (the rest) with their shares of the nets' learnt cost
    chosen by :func:`choose_cost_shares` on ``table``, and how they were chosen (``chosen_by``) and each share's
    held-out agreement in their meta; their ``metrics`` stay the nets' own, at the whole cost."""
    if len(group) < 2 or group[0].meta.get("fold") is not None or any(p.meta.get("fold") is None for p in group[1:]):
        raise ValueError("a cost share is chosen for an ensemble followed by its fold ensembles")
    share, fold_shares, rates = choose_cost_shares(group[1:], table, where)
    chosen = {"cost_share_chosen_by": chosen_by, "cost_share_held_out_category_exact": rates}
    return [replace(p, cost_share=s, meta={**p.meta, **chosen}) for p, s in zip(group, [share, *fold_shares])]

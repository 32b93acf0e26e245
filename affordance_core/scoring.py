"""A whole tool, judged: each (grasp, action) pair's predicted or simulated outcome (a nail's depth by default);
the best pair wins.

``predict_pairs`` and ``simulate_pairs`` judge the positioned models of
``assembly.tool_pairs``; predictors read each model's ``features.feature_row``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from affordance_core.assembly import ToolPairs
from affordance_core.errors import ToolInputError
from affordance_core.learning import OURS
from affordance_core.predictor import Predictor
from affordance_core.features import feature_row
from affordance_core.rows import KEYED_FEATURES, features_version
from affordance_core.task import DEFAULT_TASK, Task, get_task, task_spec
from affordance_core.trials import TrialsResult


@dataclass(frozen=True)
class Prediction:
    """One predictor's verdict on one pair: its task's outcome (a depth in m), the outcome's category and the
    ensemble spread (the outcome's unit)."""

    outcome: float
    category: int
    std: float
    task: str = DEFAULT_TASK

    def to_dict(self) -> dict:
        """Keyed by the task's ``key`` and unit: hammering's ``depth_m`` and ``std_m``, lifting's ``share`` and
        ``std_share``."""
        spec = task_spec(self.task)
        return {spec.key: self.outcome, "category": self.category, f"std_{spec.unit}": self.std}


def predict_pairs(pairs: ToolPairs, predictors: Sequence[Predictor]) -> dict[tuple[int, int], dict[str, Prediction]]:
    """Every predictor's prediction for every pair (:func:`predict_rows` on each pair's ``feature_row``, for the
    predictors' task)."""
    keys = list(pairs.models)
    tasks = {p.task for p in predictors}
    rows = [feature_row(pairs.models[key], next(iter(tasks)) if len(tasks) == 1 else None) for key in keys]
    out: dict[tuple[int, int], dict[str, Prediction]] = {key: {} for key in keys}
    for predictor in predictors:
        for key, prediction in zip(keys, predict_rows(rows, predictor)):
            out[key][predictor.name] = prediction
    return out


def predict_rows(rows: Sequence[Mapping[str, float]], predictor: Predictor) -> list[Prediction]:
    """The predictor's prediction per feature row (``features.feature_row``), clipped to what its task's
    trials can give (``TaskSpec.outcome_bounds``: no negative share of a pancake) and graded by its
    categories."""
    unknown = sorted(set(predictor.inputs) - set(rows[0]))
    if unknown:
        raise ToolInputError(predictor.name, f"reads inputs a tool model does not have: {', '.join(unknown)}")
    missing = sorted({name for row in rows for name in predictor.inputs if row[name] is None})
    if missing:  # a row worked out for another task (features.feature_row)
        raise ToolInputError(predictor.name, f"reads inputs its rows leave empty: {', '.join(missing)}")
    spec = task_spec(predictor.task)  # no world (MuJoCo) imported: scoring starts quickly
    warn_stale_features(predictor)
    outcome, std = predictor.predict_named(rows)
    return [Prediction(float(d), spec.category(float(d)), float(s), predictor.task)
            for d, s in zip(np.clip(outcome, *spec.outcome_bounds), std)]


def warn_stale_features(predictor: Predictor) -> None:
    """Warn where a predictor reads features whose formula changed since it was trained (its meta's
    ``features_version``, none before it was recorded): its inputs are no longer what it learnt from."""
    keyed = set(KEYED_FEATURES.get(predictor.task, ())) & set(predictor.inputs)
    trained, now = predictor.meta.get("features_version"), features_version(predictor.task)
    if keyed and trained != now:
        version = "an unrecorded version" if trained is None else f"version {trained}"
        warnings.warn(f"{predictor.name}: trained on {version} of the formulas of {', '.join(sorted(keyed))}, "
                      f"which are version {now} now; retrain it on a dataset generated again (its rows "
                      f"are carried over)", stacklevel=2)


def best_pair(predictions: Mapping[tuple[int, int], Mapping[str, Prediction]], predictor: str) -> tuple[int, int]:
    """The pair ``predictor`` expects the best outcome of (the deepest nail; the first proposed among equals)."""
    keys = list(predictions)
    return keys[int(np.argmax([predictions[k][predictor].outcome for k in keys]))]


def trial_seed(tool_name: str, pair: tuple[int, int], task: Task | None = None) -> str:
    """The seed of a pair's trials: tool, pair, task and its simulator version, so reruns repeat them
    exactly (hammering's seeds name no task, as before there were others)."""
    task = task or get_task(DEFAULT_TASK)
    name = "" if task.name == DEFAULT_TASK else f"{task.name}:"
    return f"{tool_name}:{pair[0]}:{pair[1]}:{name}{task.sim_version}"


def simulate_pairs(pairs: ToolPairs, n_trials: int = 10,
                   task: Task | None = None) -> dict[tuple[int, int], TrialsResult]:
    """The task's ten-trial result for every pair (hammering by default), seeded by ``trial_seed``."""
    task = task or get_task(DEFAULT_TASK)
    return {pair: task.simulate(model, n_trials, seed=trial_seed(pairs.cloud.name, pair, task))
            for pair, model in pairs.models.items()}


def primary_predictor(names: Sequence[str]) -> str:
    """The predictor whose best pair is a tool's pair: ours when present, else the last named."""
    return OURS if OURS in names else names[-1]


def deepest(results: Mapping[tuple[int, int], TrialsResult]) -> tuple[int, int]:
    """The simulated pair with the best score (the deepest nail, the most grains); ties go to the better mean,
    then the first pair."""
    return max(results, key=lambda k: (results[k].score, float(np.mean(results[k].outcomes))))


def pair_choice(n_pairs: int, labels_given: bool = False) -> str:
    """How a tool's pair was chosen, as every report says it: by labels, or the most plausible of ``n_pairs``."""
    if labels_given:
        return "labels given"
    if n_pairs == 1:
        return "natural grip (the most plausible pair)"
    return f"deepest of the {n_pairs} most plausible pairs"

"""A whole tool, judged: its parts, the (grasp, action) pairs worth trying, and each pair's predicted or
simulated nail depth; the best pair wins.

``pair_models`` segments an unlabelled cloud (or one asked to be re-segmented),
splits a one-part tool in two, fits every part once and positions the tool
for each proposed pair. ``predict_pairs`` and ``simulate_pairs`` judge those
models; ``features`` is the row of inputs every predictor reads from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from affordance_core.cloud import ToolCloud, require_parts
from affordance_core.errors import ToolInputError
from affordance_core.learning import OURS, Predictor
from affordance_core.model import COM_NAMES, INERTIA_NAMES, ToolModel, build_tool_model, fit_parts, x_offset_m
from affordance_core.categories import depth_category

NATURAL_PAIRS = 1
"""Pairs judged per tool by default: the most plausible one (``parts.propose_pairs``), as a person holds it
(thesis 7.1, "intuitive grasping"). More (``max_pairs``) judge by the deepest of the N most plausible, an
optimistic judge (benchmarks/calibration.md measures both)."""


@dataclass(frozen=True, eq=False)
class ToolPairs:
    """A fitted tool and one positioned model per proposed (grasp, action) pair, most plausible first.

    segmented: whether labels came from ``segmentation.segment`` rather than the file.
    """

    cloud: ToolCloud
    models: Mapping[tuple[int, int], ToolModel]
    part_fits: Mapping[int, object]
    segmented: bool


@dataclass(frozen=True)
class Prediction:
    """One predictor's verdict on one pair: depth (m), its category and the ensemble spread (m)."""

    depth_m: float
    category: int
    std_m: float

    def as_dict(self) -> dict:
        return {"depth_m": self.depth_m, "category": self.category, "std_m": self.std_m}


def features(model: ToolModel) -> dict[str, float]:
    """The inputs predictors read, named as the dataset's columns: the 10-vector, the three principal
    moments (kg*m^2), mass (kg), centre of mass (m) and the pivot's X-offset (m)."""
    row = dict(model.named_vector)
    row.update({name: float(v) for name, v in zip(INERTIA_NAMES, model.principal_inertia_kg_m2)})
    row.update({name: float(v) for name, v in zip(COM_NAMES, model.center_of_mass_m)})
    row["mass_kg"] = float(model.mass_kg)
    row["x_offset_m"] = x_offset_m(model)
    return row


def pair_models(cloud: ToolCloud, *, mass_kg: float | None = None, density_kg_m3: float | None = None,
                grasp_label: int | None = None, action_label: int | None = None, resegment: bool = False,
                max_pairs: int | None = NATURAL_PAIRS, parts: Mapping[int, object] | None = None) -> ToolPairs:
    """Label (segment) the cloud if needed, fit its parts and position it for each pair worth trying.

    With both labels given only that pair is built, else the ``max_pairs``
    most plausible (all when None). Give a measured ``mass_kg`` or a
    ``density_kg_m3``. ``parts``: the cloud's superquadrics when they are
    known (a built-in's own), used instead of fitting them.
    """
    from affordance_core.parts import pairable, propose_pairs
    from affordance_core.segmentation import segment

    segmented = resegment or cloud.labels is None
    if segmented and parts is not None:
        raise ValueError("known parts belong to the cloud's own labels; don't resegment it")
    if segmented:
        cloud = cloud.replace(labels=segment(cloud, auto=True))
    if grasp_label is None or action_label is None:
        cloud = pairable(cloud)
    parts, fits = (dict(parts), {}) if parts is not None else fit_parts(cloud)
    if grasp_label is not None and action_label is not None:
        require_parts(cloud.source or cloud.name, parts, grasp_label, action_label)
        pairs = [(grasp_label, action_label)]
    else:
        pairs = propose_pairs(cloud, max_pairs=max_pairs)
    mass = {"mass_kg": mass_kg} if mass_kg is not None else {"density_kg_m3": density_kg_m3}
    models = {pair: build_tool_model(cloud, parts, pair[0], pair[1], **mass) for pair in pairs}
    return ToolPairs(cloud=cloud, models=models, part_fits=fits, segmented=segmented)


def predict_pairs(pairs: ToolPairs, predictors: Sequence[Predictor]) -> dict[tuple[int, int], dict[str, Prediction]]:
    """Every predictor's prediction for every pair."""
    keys = list(pairs.models)
    rows = [features(pairs.models[key]) for key in keys]
    out: dict[tuple[int, int], dict[str, Prediction]] = {key: {} for key in keys}
    for predictor in predictors:
        unknown = sorted(set(predictor.inputs) - set(rows[0]))
        if unknown:
            raise ToolInputError(predictor.name, f"reads inputs a tool model does not have: {', '.join(unknown)}")
        depth, std = predictor.predict_named(rows)
        for key, d, s in zip(keys, depth, std):
            out[key][predictor.name] = Prediction(float(d), depth_category(float(d)), float(s))
    return out


def best_pair(predictions: Mapping[tuple[int, int], Mapping[str, Prediction]], predictor: str) -> tuple[int, int]:
    """The pair ``predictor`` expects to drive the nail deepest (the first proposed among equals)."""
    keys = list(predictions)
    return keys[int(np.argmax([predictions[k][predictor].depth_m for k in keys]))]


def trial_seed(tool_name: str, pair: tuple[int, int]) -> str:
    """The seed of a pair's trials: tool, pair and simulator version, so reruns repeat them exactly."""
    from affordance_core import sim

    return f"{tool_name}:{pair[0]}:{pair[1]}:{sim.SIM_VERSION}"


def simulate_pairs(pairs: ToolPairs, n_trials: int = 10) -> dict[tuple[int, int], object]:
    """The simulator's ten-trial result (``sim.TrialsResult``) for every pair, seeded by ``trial_seed``."""
    from affordance_core import sim

    return {pair: sim.simulate_trials(model, n_trials=n_trials, seed=trial_seed(pairs.cloud.name, pair))
            for pair, model in pairs.models.items()}


def primary_predictor(names: Sequence[str]) -> str:
    """The predictor whose best pair is a tool's pair: ours when present, else the last named."""
    return OURS if OURS in names else names[-1]


def deepest(results: Mapping[tuple[int, int], object]) -> tuple[int, int]:
    """The simulated pair with the deepest mode; ties go to the deeper mean, then the first pair."""
    return max(results, key=lambda k: (results[k].mode_m, float(np.mean(results[k].depths_m))))


def pair_choice(n_pairs: int, labels_given: bool = False) -> str:
    """How a tool's pair was chosen, as every report says it: by labels, or the most plausible of ``n_pairs``."""
    if labels_given:
        return "labels given"
    if n_pairs == 1:
        return "natural grip (the most plausible pair)"
    return f"deepest of the {n_pairs} most plausible pairs"

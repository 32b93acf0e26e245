"""Scoring a whole tool: plausible pairs, features named as the dataset's columns, predictions per pair."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from affordance_core.assembly import LoadedTool, tool_pairs
from affordance_core.learning import PREDICTOR_SPECS
from affordance_core.mass import tool_mass
from affordance_core.features import feature_row
from affordance_core.scoring import best_pair, deepest, pair_choice, predict_pairs, simulate_pairs
from affordance_core.tools import BUILTIN_TOOLS
from storage.dataset import DATASET_SCHEMA
from storage.registry import load_predictor


@pytest.fixture(scope="module")
def hammer_pairs():
    tool = BUILTIN_TOOLS["hammer"]
    cloud = tool.cloud(n_points=8000)
    return tool_pairs(LoadedTool(cloud, tool), tool_mass(cloud, mass_kg=tool.mass_kg), max_pairs=4)


def test_features_are_dataset_columns_and_cover_every_predictor(hammer_pairs):
    row = feature_row(hammer_pairs.first_model)
    assert set(row) <= set(DATASET_SCHEMA.names)
    for spec in PREDICTOR_SPECS.values():
        assert set(spec.inputs) <= set(row)
    assert row["mass_kg"] == pytest.approx(BUILTIN_TOOLS["hammer"].mass_kg)


def test_the_most_plausible_pair_comes_first_and_known_parts_are_not_refitted(hammer_pairs):
    assert list(hammer_pairs.models)[0] == (1, 2)  # the handle held, the head striking
    assert len(hammer_pairs.models) == 4 and not hammer_pairs.part_fits and not hammer_pairs.segmented


def test_a_tool_is_held_by_its_natural_grip_unless_more_pairs_are_asked_for():
    tool = BUILTIN_TOOLS["hammer"]
    cloud = tool.cloud(n_points=8000)
    natural = tool_pairs(LoadedTool(cloud, tool), tool_mass(cloud, mass_kg=tool.mass_kg))
    assert list(natural.models) == [(1, 2)]
    assert pair_choice(1) == "natural grip (the most plausible pair)"
    assert pair_choice(4) == "deepest of the 4 most plausible pairs"


def test_predictions_and_simulations_pick_their_deepest_pair(hammer_pairs):
    predictors = [load_predictor(name, "/nonexistent-store") for name in ("HP-I", "MB+IM")]
    predictions = predict_pairs(hammer_pairs, predictors)
    for name in ("HP-I", "MB+IM"):
        pair = best_pair(predictions, name)
        assert predictions[pair][name].outcome == max(p[name].outcome for p in predictions.values())
    results = simulate_pairs(hammer_pairs, n_trials=3)
    assert results[deepest(results)].score == max(r.score for r in results.values())
    assert results[(1, 2)].category >= 3


def test_an_unlabelled_scan_is_segmented_and_paired(toolweb):
    import warnings

    from affordance_core.io import load_tool

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cloud = load_tool(toolweb / "tablefork_2_3dwh.ply")
        pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=0.1))
    assert cloud.labels is None and pairs.segmented
    assert len(pairs.cloud.part_labels) >= 2 and len(pairs.models) == 1
    assert np.isclose(pairs.first_model.mass_kg, 0.1)


def test_every_task_has_a_light_spec_its_world_agrees_with():
    import subprocess
    import sys

    from affordance_core.task import TASK_MODULES, TASK_SPECS, get_task

    assert list(TASK_SPECS) == list(TASK_MODULES)
    for name, spec in TASK_SPECS.items():
        task = get_task(name)
        assert (task.name, task.unit, task.key, task.category) == (name, spec.unit, spec.key, spec.category)
    # a spec is read, graded and shown with no world imported
    code = ("import sys; from affordance_core.task import task_spec; s = task_spec('lifting_pancake'); "
            "print(s.category(0.9), s.shown(0.9), 'mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["4", "90", "%", "False"]


def test_a_task_whose_trials_cannot_be_scored_or_bounded_is_refused():
    from dataclasses import replace

    from affordance_core import lifting
    from affordance_core.task import Task, task_spec

    spec = task_spec("lifting_pancake")
    with pytest.raises(ValueError, match="aggregate 'median' is none of mode, mean"):
        Task.from_module(replace(spec, aggregate="median"), lifting)
    with pytest.raises(ValueError, match=r"outcome_bounds \(1.0, 0.0\) must increase"):
        replace(spec, outcome_bounds=(1.0, 0.0))
    with pytest.raises(ValueError, match="hold the category knots' ends 0 and 1"):
        replace(spec, outcome_bounds=(0.0, 0.5))
    assert Task.from_module(spec, lifting).aggregate == "mean"


def test_a_prediction_is_clipped_to_what_its_task_s_trials_can_give(hammer_pairs):
    from dataclasses import replace

    from affordance_core.task import task_spec

    ho = load_predictor("HO", "/nonexistent-store")
    # A regression overshoots where its task's world cannot: a share of a pancake below 0 or above 1.
    low, high = (replace(ho, name=name, y_mean=shift, meta={"task": "lifting_pancake"})
                 for name, shift in (("under", -5.0), ("over", 5.0)))
    row = feature_row(hammer_pairs.first_model)
    assert low.predict_named([row])[0][0] < 0.0 < 1.0 < high.predict_named([row])[0][0]
    predictions = predict_pairs(hammer_pairs, [low, high])[(1, 2)]
    assert (predictions["under"].outcome, predictions["under"].category) == (0.0, 1)
    assert (predictions["over"].outcome, predictions["over"].category) == (1.0, 4)
    assert task_spec("lifting_pancake").outcome_bounds == (0.0, 1.0)
    assert task_spec("hammering").outcome_bounds[0] == task_spec("scooping_grains").outcome_bounds[0] == 0.0


def test_a_predictor_trained_on_other_feature_formulas_is_warned_of(hammer_pairs):
    from dataclasses import replace

    from affordance_core.features import FEATURES_VERSION
    from affordance_core.scoring import predict_rows

    rows = [feature_row(hammer_pairs.first_model)]
    ours = load_predictor("MB+IM")
    current = replace(ours, meta={**ours.meta, "features_version": FEATURES_VERSION})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        predict_rows(rows, current)
        predict_rows(rows, load_predictor("HO"))  # reads no feature whose formula changed
    older = replace(ours, meta={**ours.meta, "features_version": FEATURES_VERSION - 1})
    with pytest.warns(UserWarning, match=f"MB\\+IM: trained on version {FEATURES_VERSION - 1} of the formulas of "
                                         f"blow_depth_m, box_clearance_m, which are version {FEATURES_VERSION} now"):
        predict_rows(rows, older)


def test_a_predictor_reading_an_input_its_rows_leave_empty_says_so(hammer_pairs):
    """A row worked out for another task leaves the inputs only this one reads empty (``features.feature_row``
    leaves the ideal scoop None outside scooping): a predictor that reads one names it, rather than fail on None."""
    from affordance_core.errors import ToolInputError
    from affordance_core.scoring import predict_rows

    row = feature_row(hammer_pairs.first_model, "hammering")
    assert row["scoop_grains"] is None
    with pytest.raises(ToolInputError, match="reads inputs its rows leave empty: blow_depth_m"):
        predict_rows([{**row, "blow_depth_m": None}], load_predictor("MB+IM"))

"""The model registry: atomic, content-addressed files, newest wins, shipped fallback, bad files named."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from affordance_core.errors import ToolInputError
from affordance_core.learning import train_predictor
from storage.registry import (list_predictors, load_predictor, model_id, read_predictor, save_predictor,
                              ship_predictor, shipped_names, task_model_name)


def tiny(name="T", created="2026-01-01T00:00:00+00:00", seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(size=(60, 2))
    return train_predictor(name, ("a", "b"), x, x.sum(axis=1), members=2, meta={"created_at": created})


def test_save_load_round_trip_in_the_store(tmp_path):
    p = tiny()
    path = save_predictor(p, tmp_path)
    assert path == tmp_path / "models" / "T" / f"{model_id(p)}.json"
    assert save_predictor(p, tmp_path) == path  # same predictor, same file
    loaded = load_predictor("T", tmp_path)
    x = np.array([[0.2, 0.7]])
    assert np.array_equal(loaded.predict(x)[0], p.predict(x)[0])
    assert not list((tmp_path / "models" / "T").glob("*.tmp*"))


def test_the_same_predictor_trained_again_is_one_model(tmp_path):
    first = save_predictor(tiny(created="2026-01-01T00:00:00+00:00"), tmp_path)
    again = save_predictor(tiny(created="2026-03-01T00:00:00+00:00"), tmp_path)  # same rows, seeds: same nets
    assert again == first and list((tmp_path / "models" / "T").glob("*.json")) == [first]
    assert load_predictor("T", tmp_path).meta["created_at"].startswith("2026-03")  # the newer run's time
    other = save_predictor(tiny(seed=3), tmp_path)  # other rows: another model
    assert other != first and len(list_predictors(tmp_path, shipped=False)) == 2


def test_newest_stored_predictor_wins(tmp_path):
    save_predictor(tiny(created="2026-01-01T00:00:00+00:00", seed=1), tmp_path)
    newer = tiny(created="2026-02-01T00:00:00+00:00", seed=2)
    save_predictor(newer, tmp_path)
    assert load_predictor("T", tmp_path).meta["created_at"] == newer.meta["created_at"]
    assert [e.created_at[:7] for e in list_predictors(tmp_path, shipped=False)] == ["2026-02", "2026-01"]


def test_shipped_predictors_serve_a_fresh_store(tmp_path):
    names = shipped_names()
    assert names[:3] == ["HO", "HP+I", "HP-I"]
    for name in names:
        predictor = load_predictor(name, tmp_path / "empty")
        assert predictor.meta.get("dataset") and predictor.metrics["test"]["rmse_m"] > 0


def test_unknown_and_corrupt_predictors_fail_clearly(tmp_path):
    with pytest.raises(ToolInputError, match="no such predictor"):
        load_predictor("nope", tmp_path, shipped=False)
    bad = tmp_path / "models" / "T" / "0000.json"
    bad.parent.mkdir(parents=True)
    bad.write_text("{not json")
    with pytest.raises(ToolInputError, match="not a readable predictor file") as err:
        load_predictor("T", tmp_path)
    assert str(bad) in str(err.value)
    bad.write_text('{"name": "T"}')
    with pytest.raises(ToolInputError, match="KeyError"):
        read_predictor(bad)
    juggler = save_predictor(dataclasses.replace(tiny(), meta={"task": "juggling"}), tmp_path)
    with pytest.raises(ToolInputError, match="not a readable predictor file .*unknown task 'juggling'"):
        read_predictor(juggler)


def test_a_task_s_predictor_is_registered_with_its_task():
    assert task_model_name("MB+IM") == "MB+IM"
    assert task_model_name("MB+IM", "lifting_pancake") == "MB+IM@lifting_pancake"
    assert tiny().task == "hammering"  # a predictor whose meta names no task is hammering's, as all were before


def test_ship_writes_the_package_file_form(tmp_path):
    p = dataclasses.replace(tiny(), name="X")
    path = ship_predictor(p, tmp_path)
    assert path.name == "X.json" and read_predictor(path).name == "X"

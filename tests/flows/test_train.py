"""train_predictors against a real Prefect server: the shipped default dataset is what the quickstart simulates, and
training on it reproduces the shipped predictors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import flows.generate as generate
import tasks.simulate as simulate
from affordance_core.assembly import base_model
from affordance_core.learning import PREDICTOR_SPECS
from affordance_core.variants import design_variants
from flows.generate import generate_dataset
from flows.train import train_predictors
from storage.dataset import read_dataset, shipped_dataset, write_batch
from affordance_core.task import task_spec
from storage.registry import SHIPPED_DIR, list_predictors, load_predictor, read_predictor
from tests.conftest import REPO_ROOT

TOLERANCE_M = 0.5e-3
"""Retrained and shipped predictions may differ by this much (mm-level: a category is 4-5 mm wide)."""
BIN_M = task_spec("hammering").bin_width
SAMPLE_EVERY = 12
"""Every 12th variant of the default design is simulated again: about 50 of its 601."""


@pytest.fixture(scope="module")
def default_store(tmp_path_factory):
    """A store holding the shipped default dataset: sweeps of the built-in hammer and pencil, as the quickstart
    builds them, the rows the shipped thesis predictors learnt from."""
    store = tmp_path_factory.mktemp("store")
    write_batch(shipped_dataset("default").to_pylist(), "default", store)
    return store


def test_the_shipped_default_dataset_is_what_the_quickstart_simulates(prefect_server, tmp_path, monkeypatch):
    shipped = {r["variant_id"]: r for r in shipped_dataset("default").to_pylist()}
    designed = [v.variant_id for name in ("hammer", "pencil")
                for v in design_variants(base_model(name), name, "sweep")]
    assert sorted(designed) == sorted(shipped)  # the whole default design, each variant once
    monkeypatch.setattr(generate, "design_variants", lambda *a, **kw: design_variants(*a, **kw)[::SAMPLE_EVERY])
    monkeypatch.setattr(generate, "simulate_variant", simulate.simulate_variant.with_options(refresh_cache=True))
    summary = generate_dataset(["hammer", "pencil"], "sweep", store=str(tmp_path))
    assert summary.failed == 0 and summary.done >= 40
    for fresh in read_dataset("default", tmp_path).to_pylist():
        kept = shipped[fresh["variant_id"]]
        assert_same_row(fresh, kept)


VOLATILE = {"created_at", "wall_time_s"}
MACHINE_HASHES = {"base_key", "mjcf_sha256"}
"""Hashes of full-precision floats: another CPU's last-bit rounding (its SIMD paths) changes them."""
SIM_OUTCOMES = {"trial_outcomes", "outcome", "category"}


def assert_same_row(fresh: dict, kept: dict) -> None:
    """The same variant simulated here and where the shipped rows were made: the design and the tool's features to
    the last few bits; each trial's depth within a bin, since a blow amplifies the last bits' difference (0.3 mm
    between two Xeons); the mode within a bin and the category the same wherever the mode is."""
    vid = fresh["variant_id"]
    exact = set(fresh) - VOLATILE - MACHINE_HASHES - SIM_OUTCOMES
    floats = {k for k in exact if isinstance(kept[k], float) or isinstance(kept[k], list) and kept[k]
              and isinstance(kept[k][0], float)}
    assert {k: fresh[k] for k in exact - floats} == {k: kept[k] for k in exact - floats}, vid
    for k in floats:
        assert fresh[k] == pytest.approx(kept[k], rel=1e-9, abs=1e-12), (vid, k)
    assert fresh["trial_outcomes"] == pytest.approx(kept["trial_outcomes"], abs=BIN_M), vid
    assert fresh["outcome"] == pytest.approx(kept["outcome"], abs=BIN_M + 1e-12), vid
    if fresh["outcome"] == pytest.approx(kept["outcome"], abs=1e-12):
        assert fresh["category"] == kept["category"], vid


def test_retrained_thesis_predictors_agree_with_the_shipped_ones(prefect_server, default_store):
    summaries = train_predictors("default", store=str(default_store))
    assert [s["predictor"] for s in summaries] == ["HO", "HP+I", "HP-I"]
    table = read_dataset("default", default_store)
    for name in ("HO", "HP+I", "HP-I"):
        fresh = load_predictor(name, default_store, shipped=False)
        shipped = read_predictor(SHIPPED_DIR / f"{name}.json")
        assert fresh.inputs == shipped.inputs == PREDICTOR_SPECS[name].inputs
        assert fresh.meta["rows"] == shipped.meta["rows"]
        x = np.column_stack([table.column(c).to_numpy() for c in fresh.inputs])
        gap = np.abs(fresh.predict(x)[0] - shipped.predict(x)[0])
        assert gap.max() < TOLERANCE_M, (name, gap.max(), fresh.meta["dataset_hash"], shipped.meta["dataset_hash"])
        assert fresh.metrics["test"]["category_exact"] > 0.9


def test_fold_ensembles_are_registered_with_their_held_out_classes(prefect_server, default_store):
    summaries = train_predictors("default", ["MB+IM"], store=str(default_store), members=2, folds=2)
    names = sorted(s["predictor"] for s in summaries)
    assert names == ["MB+IM", "MB+IM@fold0", "MB+IM@fold1"]
    held = {e.name: read_predictor(e.path).meta["held_out_classes"] for e in list_predictors(default_store, shipped=False)
            if e.name.startswith("MB+IM@")}
    assert sorted(c for classes in held.values() for c in classes) == ["hammer", "pencil"]
    # built-in bases are the product's own canonical tools: a fold keeps them
    assert read_predictor(next(e.path for e in list_predictors(default_store, shipped=False)
                               if e.name == "MB+IM@fold0")).meta["rows"] == 601
    # the folds choose the share of the nets' learnt cost before any is saved, so each is saved once: with
    # no held-out rows (built-ins only) they keep all of it
    for s in summaries:
        stored = read_predictor(s["path"])
        assert stored.cost_share == 1.0 and stored.meta["cost_share_chosen_by"] == "2 family folds of dataset default"
        assert set(stored.meta["cost_share_held_out_category_exact"].values()) == {None}  # no row to judge by
        assert len(list((default_store / "models" / s["predictor"]).glob("*.json"))) == 1


def test_unknown_predictor_and_empty_dataset_fail_clearly(prefect_server, default_store):
    with pytest.raises(ValueError, match="unknown predictors of hammering: XX"):
        train_predictors("default", ["XX"], store=str(default_store))
    with pytest.raises(ValueError, match="0 usable rows"):
        train_predictors("nothing", ["HO"], store=str(default_store))


def test_training_again_on_the_same_rows_stores_one_model(prefect_server, default_store):
    before = set((default_store / "models" / "HO").glob("*.json"))
    first = train_predictors("default", ["HO"], store=str(default_store), members=2)
    again = train_predictors("default", ["HO"], store=str(default_store), members=2)
    assert first[0]["path"] == again[0]["path"]
    assert set((default_store / "models" / "HO").glob("*.json")) - before == {Path(first[0]["path"])}


def test_train_on_too_few_rows_is_one_line_and_exit_2(prefect_server, tmp_path):
    from tests.storage.test_dataset import row

    write_batch([row(f"a{i}") for i in range(3)], "few", tmp_path)
    env = {**os.environ, "PREFECT_API_URL": prefect_server}
    result = subprocess.run([sys.executable, "-m", "affordance", "train", "--dataset", "few", "--predictor", "HO",
                             "--store", str(tmp_path)], capture_output=True, text=True, cwd=REPO_ROOT, env=env)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert errors == [f"error: {tmp_path}/datasets/few: 3 usable rows for HO (bases hammer); generate them first"]

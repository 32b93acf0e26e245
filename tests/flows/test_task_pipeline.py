"""A task other than hammering through the product as a user drives it: generate its rows, keep them apart from
hammering's, train its MB+IM and score a tool with it (real Prefect server, the installed command line)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from affordance_core.categories import share_category
from affordance_core.predictor import CATEGORY_SCALE, from_category_scale
from affordance_core.model import COM_NAMES, INERTIA_NAMES, VECTOR_NAMES
from affordance_core.task import task_spec
from storage.dataset import read_dataset, write_batch
from tests.conftest import REPO_ROOT, TOOLWEB
from tests.storage.test_dataset import row


@pytest.fixture
def affordance(prefect_server):
    env = {**os.environ, "PREFECT_API_URL": prefect_server}

    def run(*args):
        return subprocess.run([sys.executable, "-m", "affordance", *args], capture_output=True, text=True,
                              cwd=REPO_ROOT, env=env, timeout=600)
    return run


def test_lifting_rows_are_generated_into_their_own_dataset(affordance, tmp_path):
    result = affordance("generate", "--base", "spatula", "--task", "lifting_pancake", "--method", "sobol", "--n", "1",
                        "--trials", "2", "--store", str(tmp_path), "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert (summary["dataset"], summary["task"], summary["done"], summary["failed"]) == (
        "lifting_pancake", "lifting_pancake", 2, 0)
    table = read_dataset("lifting_pancake", tmp_path)
    assert set(table.column("task").to_pylist()) == {"lifting_pancake"}
    assert all(len(t) == 2 for t in table.column("trial_outcomes").to_pylist())
    trials = table.column("trial_outcomes").to_pylist()
    assert all(0.0 <= s <= 1.0 for t in trials for s in t)
    assert max(min(t) for t in trials) > 0.2  # the spatula itself lifts a good part of the pancake in each trial
    refused = affordance("generate", "--base", "hammer", "--dataset", "lifting_pancake", "--store", str(tmp_path))
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "holds rows of task lifting_pancake, not hammering" in refused.stderr
    info = json.loads(affordance("dataset", "info", "lifting_pancake", "--store", str(tmp_path), "--json").stdout)
    assert info["task"] == "lifting_pancake" and info["rows_by_base"] == {"spatula": 2}
    # a stored variant is not simulated again, so ten-trial rows would mix with these two-trial ones
    tenfold = affordance("generate", "--base", "spatula", "--task", "lifting_pancake", "--store", str(tmp_path))
    assert tenfold.returncode == 2 and "holds rows of 2 trials, not 10" in tenfold.stderr


def _lifting_rows(n: int) -> list[dict]:
    """Rows of spatula variants whose lifted share follows the blade's thickness (a1), as a lifting dataset's
    would, across the four categories (linear in a1 on the category scale ours learns): enough of them to train
    on without simulating hundreds of lifts. a1 is drawn below a2 and a3, so it stays the thinnest: lifting's
    ours sorts the semi-axes."""
    rng = np.random.default_rng(0)
    knots = task_spec("lifting_pancake").category_knots
    rows = []
    for i in range(n):
        a1 = rng.uniform(0.01, 0.05)
        along = np.clip((a1 - 0.01) / 0.03, 0.0, 1.0)
        share = float(from_category_scale(CATEGORY_SCALE[0] + along * np.ptp(CATEGORY_SCALE), knots))
        features = {**{name: float(rng.uniform(0.05, 0.5)) for name in VECTOR_NAMES}, "a1": a1,
                    **{name: float(rng.uniform(1e-5, 1e-3)) for name in INERTIA_NAMES},
                    **{name: float(rng.uniform(-0.01, 0.2)) for name in COM_NAMES}, "mass_kg": 0.05 + a1}
        rows.append({**row(f"l{i}", "spatula", depth_m=share, task="lifting_pancake"), **features,
                     "category": share_category(share)})
    return rows


def test_a_lifting_predictor_is_trained_registered_and_scores_with_its_task(affordance, tmp_path):
    write_batch(_lifting_rows(80), "lifting_rows", tmp_path)
    result = affordance("train", "--dataset", "lifting_rows", "--members", "2", "--store", str(tmp_path), "--json")
    assert result.returncode == 0, result.stderr
    [trained] = json.loads(result.stdout)["predictors"]
    assert (trained["predictor"], trained["task"]) == ("MB+IM@lifting_pancake", "lifting_pancake")
    assert "rmse_share" in trained and trained["r2"] > 0.5
    listed = json.loads(affordance("predictors", "--store", str(tmp_path), "--json").stdout)["predictors"]
    stored = {(e["name"], e["task"]) for e in listed if not e["shipped"]}
    assert stored == {("MB+IM@lifting_pancake", "lifting_pancake")}
    assert all(e["task"] == "hammering" for e in listed if e["shipped"])
    scored = affordance("score", "spatula", "--task", "lifting_pancake", "--store", str(tmp_path), "--json")
    assert scored.returncode == 0, scored.stderr
    out = json.loads(scored.stdout)
    [(name, prediction)] = out["predictions"].items()
    assert out["task"] == "lifting_pancake" and name == "MB+IM@lifting_pancake"
    assert {"share", "std_share", "category"} <= set(prediction) and "depth_m" not in prediction
    assert prediction["category"] in (1, 2, 3, 4)
    text = affordance("score", "spatula", "--task", "lifting_pancake", "--store", str(tmp_path))
    assert text.returncode == 0 and " % +- " in text.stdout
    missing = affordance("score", "spatula", "--task", "scooping_grains", "--store", str(tmp_path))
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    assert "no such predictor of scooping_grains" in missing.stderr and "affordance train --dataset scooping_grains" \
        in missing.stderr
    hammer_only = affordance("train", "--dataset", "lifting_rows", "--predictor", "HO", "--store", str(tmp_path))
    assert hammer_only.returncode == 2 and "predictor 'HO' is not one of lifting_pancake's" in hammer_only.stderr
    spatula_only = affordance("train", "--dataset", "lifting_rows", "--predictor", "SO", "--members", "2", "--store",
                              str(tmp_path), "--json")  # the thesis' HO with the spatula for the hammer
    assert spatula_only.returncode == 0, spatula_only.stderr
    assert json.loads(spatula_only.stdout)["predictors"][0]["predictor"] == "SO@lifting_pancake"
    by_spatula = affordance("score", "spatula", "--task", "lifting_pancake", "--predictor", "SO", "--store",
                            str(tmp_path), "--json")
    assert by_spatula.returncode == 0 and list(json.loads(by_spatula.stdout)["predictions"]) == ["SO@lifting_pancake"]
    by_name = affordance("score", "spatula", "--task", "lifting_pancake", "--predictor", "MB+IM@lifting_pancake",
                         "--store", str(tmp_path), "--json")
    assert by_name.returncode == 0 and json.loads(by_name.stdout)["predictions"] == out["predictions"]
    wrong = affordance("score", "spatula", "--task", "lifting_pancake", "--predictor", "HO", "--store", str(tmp_path))
    assert wrong.returncode == 2 and "HO: is not a predictor of lifting_pancake (known: SO, SP+I, SP-I, MB+IM)" in wrong.stderr
    crossed = affordance("score", "hammer", "--predictor", "MB+IM@lifting_pancake", "--store", str(tmp_path))
    assert crossed.returncode == 2 and "predicts lifting_pancake, not hammering" in crossed.stderr
    crossed = affordance("evaluate", "--tools", str(TOOLWEB), "--out", str(tmp_path / "report"),
                         "--predictor", "MB+IM@lifting_pancake", "--store", str(tmp_path))
    assert crossed.returncode == 2 and "predicts lifting_pancake, not hammering" in crossed.stderr


def test_evaluate_judges_toolweb_tools_for_lifting(affordance, tmp_path):
    write_batch(_lifting_rows(80), "lifting_rows", tmp_path)
    assert affordance("train", "--dataset", "lifting_rows", "--members", "2", "--store", str(tmp_path)).returncode == 0
    labels = tmp_path / "lifting.csv"  # two rows of ToolWeb's lifting ratings as they are: a spatula, a mug
    rated = {line.split(",")[0]: line for line in (TOOLWEB / "groundtruth_lifting_pancake.csv").read_text().split()}
    labels.write_text(rated["spatula_1_3dwh.ply"] + "\n" + rated["mug_1_3dwh.ply"] + "\n")
    out = tmp_path / "report"
    judged = affordance("evaluate", "--task", "lifting_pancake", "--tools", str(TOOLWEB), "--labels", str(labels),
                        "--trials", "1", "--out", str(out), "--store", str(tmp_path))
    assert judged.returncode == 0, judged.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["task"] == "lifting_pancake" and report["outcome"]["key"] == "share"
    assert report["judges"] == ["MB+IM@lifting_pancake", "simulator", "majority", "mass-only"]
    spatula, mug = sorted(report["tools"], key=lambda t: t["tool"], reverse=True)
    assert (spatula["rating"], mug["rating"]) == (4, 1)
    for tool in (spatula, mug):
        assert 0.0 <= tool["judges"]["simulator"]["share"] <= 1.0 and "depth_m" not in tool["judges"]["simulator"]
        assert "share" in tool["judges"]["MB+IM@lifting_pancake"]
    assert spatula["judges"]["simulator"]["share"] > mug["judges"]["simulator"]["share"]
    assert (out / "report.md").read_text().startswith("# Evaluation, lifting_pancake:")
    assert "MB+IM@lifting_pancake" in judged.stdout
    untrained = affordance("evaluate", "--task", "scooping_grains", "--tools", str(TOOLWEB), "--out",
                           str(tmp_path / "none"), "--store", str(tmp_path))
    assert untrained.returncode == 2 and "no such predictor of scooping_grains" in untrained.stderr

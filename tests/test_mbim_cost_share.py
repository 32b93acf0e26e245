"""benchmarks/mbim_cost_share.py: a share of MB+IM's learnt cost, from none (the stopped ideal blow) to all."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from affordance_core.features import feature_row
from affordance_core.learning import OURS
from affordance_core.strike import nail_travel_m
from storage.registry import load_predictor
from tests.conftest import BENCHMARK_RUN, REPO_ROOT, builtin_model


def test_all_of_the_cost_is_the_nets_and_none_of_it_the_stopped_ideal_blow():
    predictor = load_predictor(OURS)
    rows = [feature_row(builtin_model(name)) for name in ("hammer", "pencil", "ladle")]
    x = np.array([[row[n] for n in predictor.inputs] for row in rows])
    none, half, whole, shipped = predictor.predict_shares(x, (0.0, 0.5, 1.0, predictor.cost_share))
    # share 1 is the nets' whole cost, whatever share the shipped predictor takes; its own share, its depths
    assert whole == pytest.approx(replace(predictor, cost_share=1.0).predict(x)[0], rel=1e-9, abs=1e-12)
    assert shipped == pytest.approx(predictor.predict(x)[0], rel=1e-9, abs=1e-12)
    stopped = [min(r["blow_depth_m"], nail_travel_m(), r["box_clearance_m"]) for r in rows]
    assert none == pytest.approx(stopped, rel=1e-9, abs=1e-12)
    assert np.all(half >= whole - 1e-12) and np.all(half <= np.array(stopped) + 1e-12)


def test_a_store_without_fold_ensembles_is_refused_in_one_line(tmp_path):
    run = BENCHMARK_RUN / "scans_mbim_folds_mesh.json"
    done = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "mbim_cost_share.py"), "--store",
                           str(tmp_path), str(run)], cwd=REPO_ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "has no fold ensembles" in done.stderr

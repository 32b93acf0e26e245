"""benchmarks/scans.py: a saved run keeps each copy's features, so another MB+IM rescores it without a rerun."""

import json
import os
import subprocess
import sys

from tests.conftest import REPO_ROOT

SCRIPT = REPO_ROOT / "benchmarks" / "scans.py"


def scans(*args):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=REPO_ROOT, env=env, capture_output=True,
                          text=True)


def test_a_rescored_run_is_the_run_itself_when_judged_by_the_same_predictor(toolweb, tmp_path):
    run = tmp_path / "run.json"
    done = scans("--data", str(toolweb), "--limit", "2", "--presets", "clean,sl_2v_5k", "--simulate",
                 "--out", str(run))
    assert done.returncode == 0, done.stderr
    saved = json.loads(run.read_text())
    copy = saved["rows"][0]["presets"]["sl_2v_5k"]
    assert {"blow_depth_m", "box_clearance_m", "mass_kg"} <= set(copy["features"])
    assert copy["features"] != saved["rows"][0]["clean_features"]  # the scan's own fit, not the clean cloud's
    again = tmp_path / "again.json"
    done = scans("--rescore", str(run), "--out", str(again))
    assert done.returncode == 0, done.stderr
    assert json.loads(again.read_text()) == saved and "MB+IM judged 0 of 2 rated clouds" in done.stdout


def test_a_run_saved_without_features_is_refused_by_name(tmp_path):
    old = tmp_path / "old.json"  # a run of scans.py from before it saved each cloud's features
    old.write_text(json.dumps({"presets": {"sl_2v_5k": {}}, "rows": [{"name": "hammer_1", "presets": {}}]}))
    done = scans("--rescore", str(old))
    assert done.returncode == 2 and f"--rescore {old}: not a scans.py run saved with its features" \
        in done.stderr

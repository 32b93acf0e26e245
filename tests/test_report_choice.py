"""benchmarks/report_choice.py: a way of training chosen per family on the others, then judged on that family."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import BENCHMARK_RUN, REPO_ROOT, benchmark_module

SCRIPT = REPO_ROOT / "benchmarks" / "report_choice.py"


@pytest.fixture(scope="module")
def choice():
    return benchmark_module("report_choice")


def test_each_family_is_judged_by_the_way_the_other_families_chose(choice):
    classes = np.array(["a", "a", "b", "b", "c", "c"])
    target = np.array([1, 2, 1, 2, 1, 2])
    first = np.array([1, 2, 1, 2, 1, 4])   # right on a and b, half right on c
    second = np.array([4, 4, 4, 4, 1, 2])  # right on c only
    share, chosen = choice.held_out_choice(classes, [first, second], target)
    assert chosen == [0, 0, 0]  # c, right by the second way, is judged by the first: the others chose it
    assert share == pytest.approx(5 / 6)
    share, chosen = choice.held_out_choice(classes, [second, first], target)
    assert chosen == [1, 1, 1] and share == pytest.approx(5 / 6)
    _, chosen = choice.held_out_choice(classes, [first, first], target)
    assert chosen == [0, 0, 0]  # a tie keeps the first way


def test_the_shipped_toolweb_report_against_itself_keeps_the_first_and_its_own_figures(tmp_path):
    report = REPO_ROOT / "reports" / "toolweb" / "report.json"
    done = subprocess.run([sys.executable, str(SCRIPT), str(report), str(report)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    tools = [t for t in json.loads(report.read_text())["tools"] if "MB+IM" in t["judges"]]
    exact = np.mean([t["judges"]["MB+IM"]["category"] == t["rating"] for t in tools])
    assert f"| people's rating | {exact:.1%} | {exact:.1%} | {exact:.1%} | 0 of 23 families |" in done.stdout
    broken = tmp_path / "report.json"
    broken.write_text("{}")
    done = subprocess.run([sys.executable, str(SCRIPT), str(broken), str(report)], capture_output=True, text=True)
    assert done.returncode == 2 and "not an evaluation report" in done.stderr and "Traceback" not in done.stderr


def test_scan_copies_of_a_preset_are_judged_against_the_simulator_alone(tmp_path):
    scans = BENCHMARK_RUN / "scans_mbim_folds_mesh.json"
    done = subprocess.run([sys.executable, str(SCRIPT), "--preset", "sl_2v_mesh", str(scans), str(scans)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    copies = [r["presets"]["sl_2v_mesh"] for r in json.loads(scans.read_text())["rows"]]
    judged = [q for q in copies if q.get("sim_category") is not None and q.get("category") is not None]
    follows = np.mean([q["category"] == q["sim_category"] for q in judged])
    assert f"{len(judged)} tools of" in done.stdout and "people's rating" not in done.stdout
    assert f"| the simulator's category | {follows:.1%} | {follows:.1%} | {follows:.1%} | 0 of" in done.stdout
    report = REPO_ROOT / "reports" / "toolweb" / "report.json"
    done = subprocess.run([sys.executable, str(SCRIPT), "--preset", "sl_2v_mesh", str(report), str(scans)],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "not a benchmarks/scans.py result" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1

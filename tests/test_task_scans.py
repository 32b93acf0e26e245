"""benchmarks/task_scans.py: a task's simulator on scan-like copies, each judged with its family held out."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import BENCHMARK_RUN, REPO_ROOT, benchmark_module


@pytest.mark.parametrize("preset", ["sl_2v_mesh", "clean"])
def test_a_copy_is_segmented_anew_and_graded_by_the_edges_its_family_was_given(toolweb, preset):
    module = benchmark_module("task_scans")
    path = toolweb / "spatula_1_3dwh.ply"
    job = ("lifting_pancake", path, preset, 0.1, 4, 2, "clear 50 mm", (0.025, 0.775, 0.875), {})
    row = module.judge_copy(job)
    assert row["tool"] == "spatula_1_3dwh" and row["family"] == "spatula"
    assert row["segmented"] and row["segments"] >= 2  # its file's own labels dropped, segmented anew
    assert len(row["statuses"]) == 2 and 0.0 <= row["score"] <= 1.0
    assert row["category"] == 1 + int(np.sum(row["score"] > np.array(job[-2])))


def test_each_family_is_judged_by_the_choices_made_without_it_or_by_those_shipped():
    module = benchmark_module("task_scans")
    from affordance_core.task import get_task

    task = get_task("scooping_grains")
    calibration = json.loads((BENCHMARK_RUN / "scooping_calibration.json").read_text())
    own, world, edges = module.plan(task, calibration, shipped=False)
    # the bowls' fold chose a higher last edge, the spoons' a lower middle one; every fold the one world
    assert tuple(edges["bowl"]) == (0.5, 2.5, 60.5) and tuple(edges["spoon"]) == (0.5, 1.5, 30.5)
    assert set(world.values()) == {"box 7 grains wide"}
    assert own["bowl_7_3dwh"]["category"] == 3  # 38 grains: 4 under the edges shipped
    own, world, edges = module.plan(task, calibration, shipped=True)
    assert set(world.values()) == {"box 7 grains wide"} and set(edges.values()) == {(0.5, 2.5, 30.5)}
    assert own["bowl_7_3dwh"] == {"score": 38.0, "category": 4}
    lifting = json.loads((BENCHMARK_RUN / "lifting_calibration.json").read_text())
    with pytest.raises(ValueError, match="not known to be the one lifting_pancake ships"):
        module.plan(get_task("lifting_pancake"), lifting, shipped=True)


def test_the_summary_compares_each_copy_with_its_clean_cloud_and_with_people():
    module = benchmark_module("task_scans")
    rows = [{"tool": "a", "family": "spoon", "preset": "sl_2v_mesh", "rating": 2, "score": 0.3, "category": 2,
             "cpu_s": 1.0},
            {"tool": "b", "family": "spoon", "preset": "sl_2v_mesh", "rating": 2, "score": 0.0, "category": 1,
             "cpu_s": 3.0},
            {"tool": "c", "family": "bottle", "preset": "sl_2v_mesh", "rating": 1, "score": 0.0, "category": 1,
             "cpu_s": 2.0}]
    own = {tool: {"category": 1, "score": 0.0} for tool in "abc"}
    s = module.summarise(rows, own)["sl_2v_mesh"]
    assert s["tools"] == 3 and s["median_cpu_s"] == 2.0
    assert s["exact"] == 2 / 3 and s["same_as_clean"] == 2 / 3 and s["clean"]["exact"] == 1 / 3
    assert s["families"]["spoon"] == {"tools": 2, "exact": 0.5, "clean_exact": 0.0, "same_as_clean": 0.5,
                                      "categories": "21", "clean_categories": "11", "ratings": "22"}


def test_another_tasks_calibration_or_families_with_no_rated_tool_are_refused_in_one_line(tmp_path, toolweb):
    calibration = BENCHMARK_RUN / "lifting_calibration.json"
    assert json.loads(calibration.read_text())["task"] == "lifting_pancake"
    done = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "task_scans.py"), "--task",
                           "scooping_grains", "--calibration", str(calibration), "--out", str(tmp_path / "o.json")],
                          cwd=REPO_ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "not of scooping_grains" in done.stderr
    assert not (tmp_path / "o.json").exists()
    done = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "task_scans.py"), "--task",
                           "lifting_pancake", "--calibration", str(calibration), "--families", "teapot", "--toolweb",
                           str(toolweb), "--out", str(tmp_path / "o.json")], cwd=REPO_ROOT, capture_output=True,
                          text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "of the families teapot" in done.stderr


def test_a_candidate_worlds_calibration_judges_copies_in_that_world_and_never_as_shipped(tmp_path, toolweb):
    calibration = {**json.loads((BENCHMARK_RUN / "scooping_calibration.json").read_text()),
                   "scene": {"level_in_grains": False}}  # as if calibrated with --scene level_in_grains=false
    (tmp_path / "version5.json").write_text(json.dumps(calibration))
    done = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "task_scans.py"), "--task",
                           "scooping_grains", "--shipped", "--calibration", str(tmp_path / "version5.json"), "--out",
                           str(tmp_path / "o.json")], cwd=REPO_ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "not the world shipped" in done.stderr
    task = benchmark_module("task_calibration").candidate_task("scooping_grains", calibration["scene"])
    assert not any(world.level_in_grains for world in task.world_choices.values())

"""``affordance score``, ``predictors``, ``train`` and ``evaluate`` as a user runs them (subprocesses)."""

from __future__ import annotations

import json

import pytest

from tests.test_cli import affordance


def score(*args, store):
    result = affordance("score", *args, "--json", "--store", str(store))
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_score_built_ins_with_the_shipped_predictors(tmp_path):
    hammer = score("hammer", store=tmp_path)
    assert set(hammer) >= {"tool", "grasp_part", "action_part", "seconds", "predictions"}
    assert hammer["grasp_part"] == 1  # held by the handle
    assert set(hammer["predictions"]) == {"HO", "HP+I", "HP-I", "MB+IM"}
    for p in hammer["predictions"].values():
        assert set(p) >= {"depth_m", "category", "std_m"} and p["category"] >= 3 and p["std_m"] >= 0
    pencil = score("pencil", store=tmp_path)
    assert pencil["predictions"]["MB+IM"]["category"] == 1  # as the simulator says: it drives no nail
    pan = score("fryingpan", store=tmp_path)
    assert pan["predictions"]["MB+IM"]["category"] >= 3
    # beside the predictors, the blow worked out by hand, scored as the simulator scores one
    assert hammer["ideal_blow"]["category"] == 4 and pencil["ideal_blow"]["depth_m"] == 0.0 \
        and pencil["ideal_blow"]["category"] == 1
    assert pan["ideal_blow"]["depth_m"] == pytest.approx(0.028)  # the box stops the nail
    assert hammer["ideal_blow"]["box_clearance_m"] == pytest.approx(0.028)  # no part hangs below its face


def test_score_a_toolweb_tool_with_its_mass_and_one_predictor(tmp_path, toolweb):
    result = score(str(toolweb / "hammer_1_3dwh.ply"), "--mass", "0.5", "--predictor", "MB+IM", store=tmp_path)
    assert list(result["predictions"]) == ["MB+IM"] and result["mass_kg"] == pytest.approx(0.5)
    assert result["predictions"]["MB+IM"]["category"] >= 3


def test_score_bad_input_is_one_line_and_exit_2(tmp_path):
    result = affordance("score", "hammer", "--predictor", "nope", "--store", str(tmp_path))
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "no such predictor" in result.stderr
    result = affordance("score", str(tmp_path / "missing.ply"))
    assert result.returncode == 2 and "missing.ply" in result.stderr


def test_predictors_lists_the_shipped_ones(tmp_path):
    result = affordance("predictors", "--json", "--store", str(tmp_path))
    assert result.returncode == 0, result.stderr
    entries = json.loads(result.stdout)["predictors"]
    assert [e["name"] for e in entries if e["shipped"]] == ["HO", "HP+I", "HP-I", "MB+IM"]


def test_train_without_a_dataset_says_so(tmp_path):
    result = affordance("train", "--store", str(tmp_path))
    assert result.returncode == 2 and "no such dataset" in result.stderr
    result = affordance("train", "--predictor", "XX", "--store", str(tmp_path))
    assert result.returncode == 2 and "unknown predictor" in result.stderr


def test_evaluate_bad_labels_is_one_line_and_exit_2(tmp_path, toolweb):
    labels = tmp_path / "labels.csv"
    labels.write_text("hammer_1_3dwh.ply,heavy,4\n")
    result = affordance("evaluate", "--tools", str(toolweb), "--labels", str(labels), "--out", str(tmp_path / "r"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "labels.csv:1" in result.stderr
    assert not (tmp_path / "r").exists()


def test_segment_writes_a_labelled_ply_and_a_picture(tmp_path, toolweb):
    from affordance_core.io import load_tool

    out, png = tmp_path / "hammer_seg.ply", tmp_path / "hammer_seg.png"
    result = affordance("segment", str(toolweb / "hammer_1_3dwh.ply"), "--auto", "--out", str(out), "--png", str(png))
    assert result.returncode == 0, result.stderr
    cloud = load_tool(out)
    assert cloud.labels is not None and 2 <= len(cloud.part_labels) <= 4
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    result = affordance("segment", "hammer", "--auto", "--max-cuts", "2", "--out", str(out))
    assert result.returncode == 2 and "--auto" in result.stderr
    result = affordance("segment", "hammer", "--out", str(tmp_path / "x.txt"))
    assert result.returncode == 2 and result.stderr.startswith("error: ")


def test_fit_resegments_on_request(tmp_path, toolweb):
    result = affordance("fit", str(toolweb / "hammer_1_3dwh.ply"), "--resegment", "--grasp-point", "0.28,0,0",
                        "--action-point", "-0.14,0,0", "--json")
    assert result.returncode == 0, result.stderr
    assert len(json.loads(result.stdout)["parts"]) >= 2


def test_fit_an_unlabelled_scan_takes_its_most_plausible_pair(toolweb):
    result = affordance("fit", str(toolweb / "tablefork_2_3dwh.ply"), "--mass", "0.1", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert len(out["parts"]) >= 2 and out["grasp_part"] != out["action_part"]


def test_a_binary_file_as_labels_or_masses_is_one_line(tmp_path, toolweb):
    result = affordance("evaluate", "--tools", str(toolweb), "--labels", str(toolweb / "hammer_1_3dwh.ply"),
                        "--out", str(tmp_path / "r"))
    assert result.returncode == 2 and "not a text CSV" in result.stderr and result.stderr.count("\n") == 1
    result = affordance("generate", "--base", "hammer", "--masses", str(toolweb / "hammer_1_3dwh.ply"),
                        "--store", str(tmp_path))
    assert result.returncode == 2 and "not a text CSV" in result.stderr

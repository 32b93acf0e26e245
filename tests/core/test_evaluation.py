"""Evaluation: labels read as ToolWeb writes them, the baselines, the metrics and the written report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.evaluation import (agreement, class_folds, fit_mass_thresholds, mass_category, read_labels,
                                        read_masses, report_outcome, spearman, summarise, tool_class, write_report)


def test_tool_class_from_toolweb_names():
    assert tool_class("hammer_3_3dwh") == "hammer"
    assert tool_class("Tablefork_12_3dwh.ply") == "tablefork"
    assert tool_class("fyingpan_1_3dwh") == "fryingpan"
    assert tool_class("hammer") == "hammer"


def test_class_folds_hold_whole_classes_out():
    names = ["hammer_1_3dwh", "hammer_2_3dwh", "mug_1_3dwh", "spoon_1_3dwh", "hammer"]
    folds = class_folds(names, 2)
    assert sorted(c for f in folds for c in f) == ["hammer", "mug", "spoon"]
    assert all(len(set(f)) == len(f) for f in folds)


def test_read_labels_of_the_toolweb_csv_as_it_is(toolweb):
    with pytest.warns(ToolDataWarning, match="9 rows left out"):
        tools, unmatched = read_labels(toolweb / "groundtruth_hammering_nail.csv", toolweb)
    # 116 lines: 8 name files the folder numbers differently, Tablefork_12 twice with two masses
    assert len(tools) == 106 and len(unmatched) == 9
    assert any("Spoon_11_3dwh.ply" in u for u in unmatched)
    assert "tablefork_12_3dwh.ply" not in {t.path.name for t in tools}
    names = {t.path.name for t in tools}
    assert "bowl_4_3dwh.ply" in names  # the CSV says Bowl_4
    hammer = next(t for t in tools if t.path.name == "hammer_1_3dwh.ply")
    assert hammer.rating == 4 and hammer.mass_kg > 0.2
    masses = read_masses(toolweb / "groundtruth_hammering_nail.csv")
    assert masses["hammer_1_3dwh"] == hammer.mass_kg


@pytest.mark.parametrize("text, problem", [
    ("nosuch.ply,0.1,2\n", "names no tool file"),
    ("hammer_1_3dwh.ply,heavy,2\n", "must be numbers"),
    ("hammer_1_3dwh.ply,0.3,7\n", "rating 1-4"),
    ("hammer_1_3dwh.ply\n", "expected file,mass_kg,rating"),
])
def test_bad_labels_name_the_line(tmp_path, toolweb, text, problem):
    csv = tmp_path / "labels.csv"
    csv.write_text(text)
    with pytest.raises(ToolInputError, match=problem) as err:
        read_labels(csv, toolweb)
    assert str(csv) in str(err.value)


def test_mass_thresholds_recover_a_mass_rule():
    rng = np.random.default_rng(0)
    mass = rng.uniform(0.01, 1.5, 500)
    cats = 1 + (mass > 0.1) + (mass > 0.4) + (mass > 0.9)
    thresholds = fit_mass_thresholds(mass, cats)
    assert np.mean([mass_category(m, thresholds) == c for m, c in zip(mass, cats)]) > 0.97
    assert thresholds == sorted(thresholds)


def test_agreement_and_spearman():
    a = agreement([1, 2, 3, 4], [1, 3, 3, 2])
    assert a == {"mean_abs_category_diff": 0.75, "exact": 0.5, "within_one": 0.75}
    assert spearman([1, 2, 3], [2, 4, 9]) == pytest.approx(1.0)
    assert np.isnan(spearman([1, 1, 1], [1, 2, 3]))


def _report(n=6, task="hammering", per_rating=0.003):
    outcome = report_outcome(task)
    tools = []
    for i in range(n):
        rating = 1 + i % 4
        tools.append({"tool": f"tool_{i}_3dwh", "class": ["mug", "hammer"][i % 2], "rating": rating,
                      "grasp_part": 1, "action_part": 2,
                      "judges": {"P": {"category": rating, outcome["key"]: per_rating * rating},
                                 "simulator": {"category": min(4, rating + 1),
                                               outcome["key"]: 1.2 * per_rating * rating},
                                 "majority": {"category": 2}}})
    judges = ["P", "simulator", "majority"]
    from affordance_core.evaluation import per_class

    return {"task": task, "outcome": outcome, "tools_dir": "d", "labels": "l.csv", "judges": judges, "tools": tools,
            "errors": [], "summary": summarise(tools, judges, outcome["key"]), "per_class": per_class(tools, judges)}


def test_summary_numbers():
    report = _report()
    assert report["summary"]["P"]["exact"] == 1.0
    assert report["summary"]["P"]["spearman_outcome_rating"] == pytest.approx(1.0)
    assert report["summary"]["P"]["vs_simulator"]["mean_abs_category_diff"] == pytest.approx(5 / 6)
    assert np.isnan(report["summary"]["majority"]["spearman_outcome_rating"])


def test_a_lifting_report_reads_its_outcome_as_a_share(tmp_path):
    report = _report(task="lifting_pancake", per_rating=0.2)
    assert report["outcome"]["key"] == "share" and report["outcome"]["aggregate"] == "mean"
    assert report["summary"]["P"]["spearman_outcome_rating"] == pytest.approx(1.0)
    text = write_report(report, tmp_path / "lifting")["md"].read_text()
    assert text.startswith("# Evaluation, lifting_pancake:")
    assert "Spearman pancake lifted~rating" in text and "## Per tool (category, pancake lifted in %)" in text
    assert "| tool_3_3dwh | 4 | 4 (80) | 4 (96) | 2 |" in text  # the share read as a percentage


def test_report_files_are_written(tmp_path):
    paths = write_report(_report(), tmp_path / "out")
    data = json.loads(paths["json"].read_text())
    assert data["summary"]["P"]["exact"] == 1.0
    text = paths["md"].read_text()
    assert "| P | 0.00 | 100% |" in text and "## Per tool" in text
    for key in ("per_tool_png", "summary_png"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_near_synonym_classes_fold_together():
    names = ["hammer_1_3dwh", "mallet_1_3dwh", "fyingpan_1_3dwh", "skillet_2_3dwh", "spoon_1_3dwh",
             "tablespoon_3_3dwh", "mug_1_3dwh", "kitchenknife_1_3dwh", "tableknife_2_3dwh"]
    for folds in (2, 3, 5):
        together = [set(f) for f in class_folds(names, folds)]
        for pair in ({"hammer", "mallet"}, {"fryingpan", "skillet"}, {"spoon", "tablespoon"},
                     {"kitchenknife", "tableknife"}):
            assert any(pair <= f for f in together), (folds, pair)

"""evaluate_predictors against a real Prefect server, on a handful of ToolWeb tools."""

from __future__ import annotations

import json

from flows.evaluate import evaluate_predictors


def test_evaluate_a_few_toolweb_tools(prefect_server, tmp_path, toolweb):
    labels = tmp_path / "labels.csv"
    # one labelled hammer, one labelled mug, one unlabelled fork (segmented on the way), one missing file
    labels.write_text("hammer_8_3dwh.ply,0.6,4,600\nmug_1_3dwh.ply,0.3,2,300\ntablefork_2_3dwh.ply,0.1,2,100\n"
                      "Tablefork_1_3dwh.ply,0.1,2,100\n")
    out = tmp_path / "report"
    report = evaluate_predictors(str(toolweb), str(labels), str(out), n_trials=4)
    assert [t["tool"] for t in report["tools"]] == ["hammer_8_3dwh", "mug_1_3dwh", "tablefork_2_3dwh"]
    assert report["unmatched_label_rows"] == [f"{labels}:4: Tablefork_1_3dwh.ply"]
    assert report["judges"] == ["HO", "HP+I", "HP-I", "MB+IM", "simulator", "ideal-blow", "majority", "mass-only"]
    hammer, mug, fork = report["tools"]
    assert not hammer["segmented"] and fork["segmented"] and fork["parts"] >= 2
    assert hammer["judges"]["simulator"]["category"] >= 3 and hammer["judges"]["MB+IM"]["category"] >= 3
    assert hammer["judges"]["ideal-blow"]["category"] >= 3 and fork["judges"]["ideal-blow"]["category"] <= 2
    for tool in report["tools"]:
        assert set(tool["judges"]) == set(report["judges"])
    assert report["summary"]["simulator"]["tools"] == 3
    written = json.loads((out / "report.json").read_text())
    assert written["summary"]["MB+IM"] == report["summary"]["MB+IM"]
    assert written["summary"]["majority"]["spearman_outcome_rating"] is None  # NaN is written as null: strict JSON
    assert written["predictors"]["HO"]["tools_of_a_seen_family"] == 0  # the thesis' nets saw no ToolWeb tool
    assert "| MB+IM |" in (out / "report.md").read_text()
    for png in ("per_tool.png", "summary.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

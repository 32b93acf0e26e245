"""benchmarks/task_calibration.py's judging: edges, and an outcome's or a world's own constant, chosen on the other
families."""

import warnings
from types import SimpleNamespace

import pytest

from tests.conftest import benchmark_module


@pytest.fixture(scope="module")
def calibration():
    return benchmark_module("task_calibration")


def rows(high_for_good: dict[str, float]) -> list[dict]:
    """Four families of two tools, rated 1 and 4; each outcome choice gives its share to the good tool."""
    out = []
    for family in ("a", "b", "c", "d"):
        for rating in (1, 4):
            share = {name: (value if rating == 4 else 0.0) for name, value in high_for_good.items()}
            out.append({"tool": f"{family}_{rating}", "family": family, "rating": rating, "score": share["low"],
                        "outcomes": [share["low"]] * 3, "choices": {name: [v] * 3 for name, v in share.items()}})
    return out


def test_the_outcome_that_tells_tools_apart_is_chosen_on_the_other_families(calibration):
    # Under "low" every tool lifts nothing; under "high" the good ones lift everything.
    task = SimpleNamespace(name="lifting_pancake", unit="share", aggregate="mean", sim_version="1", bin_width=0.05,
                           outcome_choices={"low": None, "high": None}, world_choices=None)
    summary = calibration.judge(task, rows({"low": 0.0, "high": 1.0}), 3, (0.025, 0.475, 0.875))
    assert summary["chosen_outcome_on_all"] == "high"
    assert set(summary["chosen_outcome_per_family"].values()) == {"high"}
    assert summary["held_out_family"]["exact"] == 1.0 and summary["held_out_family"]["spearman"] > 0.8
    assert [r["held_out_category"] for r in summary["per_tool"]] == [1, 4] * 4


def test_choices_are_scored_by_the_task_s_aggregate(calibration):
    # The good tools lift everything in one trial of three: their mean is a third, their mode nothing.
    table = rows({"low": 0.0})
    for r in table:
        r["choices"]["low"] = [0.0, 0.0, 1.0 * (r["rating"] == 4)]
    for aggregate, exact in (("mean", 1.0), ("mode", 0.5)):
        task = SimpleNamespace(name="lifting_pancake", unit="share", aggregate=aggregate, sim_version="3",
                               bin_width=0.05, outcome_choices={"low": None}, world_choices=None)
        summary = calibration.judge(task, table, 3, (0.025, 0.075, 0.125, 0.175))
        assert summary["aggregate"] == aggregate and summary["held_out_family"]["exact"] == exact


def test_a_task_without_choices_is_judged_by_its_trials(calibration):
    task = SimpleNamespace(name="scooping_grains", unit="grains", aggregate="mode", sim_version="2", bin_width=1.0,
                           outcome_choices=None, world_choices=None)
    table = [{**r, "score": 30.0 * (r["rating"] == 4), "outcomes": [30.0 * (r["rating"] == 4)] * 3}
             for r in rows({"low": 0.0})]
    summary = calibration.judge(task, table, 3, (0.5, 12.5, 25.5))
    assert summary["outcome_grid"] == [] and summary["chosen_on_all"] == [0.5, 12.5, 25.5]
    assert summary["held_out_family"]["exact"] == 1.0
    # a cache written before scores had an aggregate names the score "mode"
    old = [{**{k: v for k, v in r.items() if k != "score"}, "mode": r["score"]} for r in table]
    assert calibration.judge(task, old, 3, (0.5, 12.5, 25.5))["per_tool"] == summary["per_tool"]


def test_a_cached_tool_is_reused_only_as_the_same_positioned_tool_under_the_same_mujoco(calibration, toolweb):
    import mujoco

    path = toolweb / "kitchenknife_2_3dwh.ply"
    fresh = calibration.simulate_tool(("lifting_pancake", path, 0.2157, 3, 1, None, None, None))
    assert fresh["pair"] == [1, 0] and fresh["mujoco"] == mujoco.__version__  # held by its handle
    again = calibration.simulate_tool(("lifting_pancake", path, 0.2157, 3, 1, fresh, None, None))
    assert again == {**fresh, "reused": True}
    for stale in ({**fresh, "base_key": "held by the blade"}, {**fresh, "mujoco": "3.0.0"}, {**fresh, "rating": 2}):
        again = calibration.simulate_tool(("lifting_pancake", path, 0.2157, 3, 1, stale, None, None))
        assert "reused" not in again and again["outcomes"] == fresh["outcomes"]


def test_the_world_that_tells_tools_apart_is_chosen_on_the_other_families(calibration):
    task = SimpleNamespace(name="scooping_grains", unit="grains", aggregate="mode", sim_version="4", bin_width=1.0,
                           outcome_choices=None, world_choices={"wide": None, "narrow": None})
    table = rows({"low": 0.0, "wide": 0.0, "narrow": 30.0})
    for r in table:
        del r["choices"]["low"]
    summary = calibration.judge(task, table, 3, (0.5, 12.5, 25.5))
    assert summary["chosen_outcome_on_all"] == "narrow" and summary["choice_of"] == "world"
    assert summary["held_out_family"]["exact"] == 1.0
    summary.update(command="test", failed=[])
    assert "The world is chosen with them, from wide, narrow" in calibration.markdown(summary)


def test_a_tool_is_simulated_in_every_candidate_world_and_reused_only_for_the_same_worlds(calibration, toolweb):
    from affordance_core import scooping

    path = toolweb / "mug_1_3dwh.ply"
    row = calibration.simulate_tool(("scooping_grains", path, 0.2026, 3, 1, None, None, None))
    assert list(row["choices"]) == list(scooping.WORLD_CHOICES)
    assert row["outcomes"] == row["choices"][next(iter(scooping.WORLD_CHOICES))]
    again = calibration.simulate_tool(("scooping_grains", path, 0.2026, 3, 1, row, None, None))
    assert again == {**row, "reused": True}
    other_worlds = {**row, "choices": {**row["choices"], "box 5 grains wide": [0.0]}}  # version 5's two
    assert "reused" not in calibration.simulate_tool(("scooping_grains", path, 0.2026, 3, 1, other_worlds, None,
                                                       None))


def test_a_candidate_world_is_the_shipped_candidates_changed_and_is_cached_apart(calibration, toolweb):
    from affordance_core import scooping

    task = calibration.candidate_task("scooping_grains", {"level_in_grains": False}, ["box 7 grains wide"])
    assert task.world_choices == {"box 7 grains wide": scooping.SceneParams(level_in_grains=False)}  # version 5's
    assert calibration.candidate_task("scooping_grains").world_choices == scooping.WORLD_CHOICES
    job = ("scooping_grains", toolweb / "mug_1_3dwh.ply", 0.2026, 3, 1)
    row = calibration.simulate_tool((*job, None, {"level_in_grains": False}, ["box 7 grains wide"]))
    assert row["scene"] == {"level_in_grains": False} and list(row["choices"]) == ["box 7 grains wide"]
    assert calibration.simulate_tool((*job, row, {"level_in_grains": False}, ["box 7 grains wide"]))["reused"]
    assert "reused" not in calibration.simulate_tool((*job, row, {}, ["box 7 grains wide"]))  # the shipped world


def test_a_candidate_world_names_only_the_worlds_fields_and_candidates(calibration):
    assert calibration.scene_change("box_width_grains=5", "scooping_grains") == ("box_width_grains", 5)
    assert calibration.scene_change("level_in_grains=true", "scooping_grains") == ("level_in_grains", True)
    for bad in ("level_in_grains", "grain_colour=1", "grain_friction=rough"):
        with pytest.raises(ValueError, match="--scene"):
            calibration.scene_change(bad, "scooping_grains")
    with pytest.raises(ValueError, match="no candidate world 'box 9 grains wide'"):
        calibration.candidate_task("scooping_grains", {}, ["box 9 grains wide"])
    with pytest.raises(ValueError, match="no candidate worlds"):
        calibration.candidate_task("lifting_pancake", {"level_in_grains": True})


def test_a_world_chosen_on_a_panel_is_also_judged_on_the_tools_outside_it(calibration, toolweb):
    task = SimpleNamespace(name="scooping_grains", unit="grains", aggregate="mode", sim_version="5", bin_width=1.0,
                           outcome_choices=None, world_choices=None)
    table = [{**r, "file": r["tool"], "score": 30.0 * (r["rating"] == 4), "outcomes": [30.0 * (r["rating"] == 4)] * 3}
             for r in rows({"low": 0.0})]
    table[0]["outcomes"] = [30.0] * 3  # a_1, on the panel, is called 4 held out
    summary = calibration.judge(task, table, 3, (0.5, 12.5, 25.5), panel={"a_1", "a_4"})
    outside = summary["held_out_outside_panel"]
    assert outside["tools"] == 6 and outside["exact"] == 1.0 and summary["held_out_family"]["exact"] == 7 / 8
    assert "on the 6 tools outside the panel" in calibration.markdown({**summary, "command": "test", "failed": []})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labelled, _ = calibration.read_labels(toolweb / "groundtruth_scooping_grains.csv", toolweb)
    panel = calibration.panel_tools(labelled, 2)
    assert len(panel) == 29 and {t.path.stem for t in panel} >= {"bowl_2_3dwh", "bowl_5_3dwh", "spoon_10_3dwh"}

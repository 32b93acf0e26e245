"""Levenberg-Marquardt MLP ensembles: they learn, stop early, and round-trip through their dict form."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from affordance_core import scooping
from affordance_core.categories import GRAINS_EDGES, SHARE_EDGES, share_category
from affordance_core.learning import COST_SHARES, PREDICTOR_SPECS, regression_metrics, task_specs, train_predictor
from affordance_core.nets import HIDDEN, split_indices
from affordance_core.predictor import Predictor, from_category_scale, to_category_scale
from affordance_core.task import task_spec


def smooth_data(n=400, seed=0, noise=0.0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 3)) * [0.05, 2.0, 300.0]  # mixed units: standardisation must cope
    y = 0.01 * np.sin(2 * x[:, 0] / 0.05) + 0.004 * x[:, 1] ** 2 + 1e-5 * x[:, 2]
    return x, y + noise * rng.standard_normal(n)


def test_split_is_70_15_15_disjoint_and_seeded():
    train, val, test = split_indices(200, seed=3)
    assert (len(train), len(val), len(test)) == (140, 30, 30)
    assert len(set(train) | set(val) | set(test)) == 200
    assert np.array_equal(split_indices(200, seed=3)[0], train)
    assert not np.array_equal(split_indices(200, seed=4)[0], train)


def test_lm_learns_a_smooth_function_to_high_r2():
    x, y = smooth_data()
    predictor = train_predictor("t", ("a", "b", "c"), x, y, members=3)
    assert predictor.metrics["test"]["r2"] > 0.99
    assert predictor.metrics["test_members_mean"]["r2"] > 0.98
    assert len(predictor.nets) == 3 and predictor.nets[0].w1.shape == (HIDDEN, 3)


def test_early_stopping_on_noisy_data_keeps_the_best_validation_weights():
    x, y = smooth_data(noise=0.01)
    predictor = train_predictor("t", ("a", "b", "c"), x, y, members=2)
    assert set(predictor.metrics["stops"]) == {"validation stop"}
    assert max(predictor.metrics["epochs"]) < 1000


def test_ensemble_spread_is_real_and_members_differ():
    x, y = smooth_data(n=200, noise=0.002)
    predictor = train_predictor("t", ("a", "b", "c"), x, y, members=4)
    far = np.array([[0.2, 8.0, 1000.0]])  # well outside the training range: members disagree
    mean, std = predictor.predict(far)
    members = predictor.predict_members(far)
    assert np.isclose(mean[0], members.mean()) and std[0] > 0
    assert len({round(float(m), 9) for m in members[:, 0]}) == 4


def test_dict_round_trip_predicts_the_same():
    x, y = smooth_data(n=100)
    predictor = train_predictor("t", ("a", "b", "c"), x, y, members=2, meta={"dataset": "d"})
    again = Predictor.from_dict(predictor.to_dict())
    assert np.array_equal(again.predict(x)[0], predictor.predict(x)[0])
    assert again.meta == {"dataset": "d"} and again.inputs == ("a", "b", "c")


def test_bad_training_input_is_refused():
    x, y = smooth_data(n=100)
    with pytest.raises(ValueError, match="too few"):
        train_predictor("t", ("a", "b", "c"), x[:10], y[:10])
    with pytest.raises(ValueError, match="NaN"):
        train_predictor("t", ("a", "b", "c"), np.where(x > 0.04, np.nan, x), y)
    predictor = train_predictor("t", ("a", "b", "c"), x, y, members=1)
    with pytest.raises(ValueError, match="takes 3 inputs"):
        predictor.predict(x[:, :2])


def test_category_metrics_use_the_design_thresholds():
    m = regression_metrics(np.array([0.0, 0.004, 0.012]), np.array([0.0005, 0.006, 0.011]))
    assert m["category_exact"] == pytest.approx(2 / 3) and m["category_within_one"] == 1.0


def test_the_thesis_predictors_have_the_thesis_inputs():
    assert len(PREDICTOR_SPECS["HO"].inputs) == 10 and PREDICTOR_SPECS["HO"].bases == ("hammer",)
    assert len(PREDICTOR_SPECS["HP+I"].inputs) == 13 and PREDICTOR_SPECS["HP+I"].bases == ("hammer", "pencil")
    assert PREDICTOR_SPECS["HP-I"].inputs == PREDICTOR_SPECS["HO"].inputs
    assert PREDICTOR_SPECS["MB+IM"].inputs[:14] == PREDICTOR_SPECS["HP+I"].inputs + ("mass_kg",)
    assert PREDICTOR_SPECS["MB+IM"].bases is None


@pytest.mark.parametrize("task, tool, letter", [("lifting_pancake", "spatula", "S"), ("scooping_grains", "ladle", "L")])
def test_lifting_and_scooping_have_the_thesis_three_on_their_own_canonical_tool(task, tool, letter):
    specs = task_specs(task)
    assert list(specs) == [f"{letter}O", f"{letter}P+I", f"{letter}P-I", "MB+IM"]
    for suffix, thesis in (("O", "HO"), ("P+I", "HP+I"), ("P-I", "HP-I")):
        spec = specs[letter + suffix]
        assert spec.inputs == PREDICTOR_SPECS[thesis].inputs and not spec.log_depth
        assert spec.bases == tuple(tool if b == "hammer" else b for b in PREDICTOR_SPECS[thesis].bases)
        assert "hammer" not in spec.description
    assert specs["MB+IM"].bases is None and not specs["MB+IM"].log_depth
    assert task_specs("hammering") is PREDICTOR_SPECS


def test_log_inputs_and_log_depth_round_trip_and_stay_non_negative():
    x, y = smooth_data(n=200)
    x[:, 2] = np.abs(x[:, 2]) + 1.0  # a positive scale input, learnt as its log
    y = np.abs(y)
    predictor = train_predictor("t", ("a", "b", "c"), x, y, members=2, log_inputs=("c",), log_depth=True)
    assert predictor.log_depth and predictor.log_inputs == ("c",)
    assert (predictor.predict_members(x) > -1e-3).all()  # depth = expm1(target) / 1000 > -1 mm
    again = Predictor.from_dict(predictor.to_dict())
    assert np.array_equal(again.predict(x)[0], predictor.predict(x)[0])
    with pytest.raises(ValueError, match="not inputs"):
        train_predictor("t", ("a", "b", "c"), x, y, log_inputs=("d",))


def test_the_category_scale_gives_each_category_one_unit_and_inverts():
    knots = (0.0, *SHARE_EDGES, 1.0)
    assert np.allclose(to_category_scale(np.array(knots), knots), [0.5, 1.5, 2.5, 3.5, 4.5])
    share = np.array([-0.01, 0.0, 0.01, 0.3, 0.62, 0.9, 1.0, 1.2])
    scale = to_category_scale(share, knots)
    assert np.allclose(from_category_scale(scale, knots), share)
    # a category is the unit its outcome lands in on the scale
    assert [share_category(s) for s in share] == [int(np.clip(np.floor(c + 0.5), 1, 4)) for c in scale]
    assert np.all(np.diff(scale) > 0)  # monotone, and linear beyond the end knots
    assert scale[0] == pytest.approx(0.5 - 0.01 / SHARE_EDGES[0])
    assert scale[-1] == pytest.approx(4.5 + 0.2 / (1.0 - SHARE_EDGES[2]))


def test_ours_learns_another_tasks_outcome_on_its_category_scale():
    assert task_specs("lifting_pancake")["MB+IM"].category_knots == (0.0, *SHARE_EDGES, 1.0)
    assert task_specs("scooping_grains")["MB+IM"].category_knots == (0.0, *GRAINS_EDGES, 500.0)
    assert task_spec("scooping_grains").category_knots[-1] == scooping.SceneParams().max_grains  # a box's most
    assert PREDICTOR_SPECS["MB+IM"].category_knots is None  # hammering's learns log depths
    assert task_specs("lifting_pancake")["SO"].category_knots is None  # the thesis' learn the outcome as it is
    # a bimodal share, as lifting's rows are: mostly none, some most of the pancake
    x, _ = smooth_data(n=300)
    share = np.where(x[:, 0] > 0.02, 0.8, 0.0) + np.where(np.abs(x[:, 1]) < 0.2, 0.1, 0.0) * (x[:, 0] > 0.02)
    knots = (0.0, *SHARE_EDGES, 1.0)
    predictor = train_predictor("t", ("a", "b", "c"), x, share, members=2, category=share_category, unit="share",
                                category_knots=knots)
    again = Predictor.from_dict(predictor.to_dict())
    assert again.category_knots == knots and np.array_equal(again.predict(x)[0], predictor.predict(x)[0])
    assert predictor.metrics["test"]["category_exact"] >= 0.9
    bad = predictor.to_dict() | {"category_knots": [0.0, 0.5, 0.4, 0.7, 1.0]}
    with pytest.raises(ValueError, match="increasing"):
        Predictor.from_dict(bad)
    with pytest.raises(ValueError, match="not both"):
        train_predictor("t", ("a", "b", "c"), x, share, log_depth=True, category_knots=knots)


def test_lifting_learns_the_action_part_s_semi_axes_thinnest_first():
    """Lifting lays the action part by its principal axes, so which fitted axis is the blade's thickness must not
    matter to its MB+IM: a row and the same row with a1..a3 permuted predict alike; elsewhere the labels stay."""
    assert task_specs("lifting_pancake")["MB+IM"].sorted_axes
    assert not task_specs("scooping_grains")["MB+IM"].sorted_axes and not PREDICTOR_SPECS["MB+IM"].sorted_axes
    assert not task_specs("lifting_pancake")["SO"].sorted_axes  # the thesis' three read the vector as it is
    rng = np.random.default_rng(0)
    axes = rng.uniform(0.001, 0.2, (300, 3))
    x = np.column_stack([axes, rng.uniform(-1, 1, 300)])
    share = np.clip(1.0 - 100 * axes.min(axis=1), 0.0, 1.0)  # only the thinnest axis matters, as for a blade
    inputs = ("a1", "a2", "a3", "angle_z")
    predictor = train_predictor("t", inputs, x, share, members=2, category=share_category, unit="share",
                                log_inputs=("a1", "a2", "a3"), category_knots=(0.0, *SHARE_EDGES, 1.0),
                                sorted_axes=True)
    assert np.all(np.diff(predictor.x_mean[:3]) > 0)  # trained on the sorted axes, not only predicting with them
    assert predictor.metrics["test"]["category_exact"] >= 0.8
    permuted = x[:, [2, 0, 1, 3]]
    assert np.allclose(predictor.predict(permuted)[0], predictor.predict(x)[0])
    again = Predictor.from_dict(predictor.to_dict())
    assert again.sorted_axes and np.array_equal(again.predict(x)[0], predictor.predict(x)[0])
    labelled = train_predictor("t", inputs, x, share, members=1)
    assert "sorted_axes" not in labelled.to_dict()  # a predictor without it is written as before
    assert not np.allclose(labelled.predict(permuted)[0], labelled.predict(x)[0])
    with pytest.raises(ValueError, match="sorted_axes"):
        Predictor.from_dict(predictor.to_dict() | {"sorted_axes": "yes"})
    with pytest.raises(ValueError, match="a1, a2, a3"):
        Predictor.from_dict(labelled.to_dict() | {"inputs": ["a", "b", "c", "d"], "sorted_axes": True})
    assert not Predictor.from_dict(labelled.to_dict() | {"sorted_axes": False}).sorted_axes
    with pytest.raises(ValueError, match="a1, a2, a3"):
        train_predictor("t", ("a", "b", "c"), x[:, :3], share, sorted_axes=True)


def test_an_offset_predictor_learns_what_a_shape_costs_a_depth_worked_out_by_hand():
    # rows whose outcome is the hand-worked depth (up to the box's stop) halved where a glance costs it half
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(1e-4, 0.05, 400)])
    y = np.minimum(x[:, 1], 0.028) * np.where(x[:, 0] > 0.5, 0.5, 1.0)
    predictor = train_predictor("t", ("glance", "ideal"), x, y, members=2, log_inputs=("ideal",), log_depth=True,
                                offset=("ideal", 0.028))
    assert predictor.metrics["test"]["category_exact"] >= 0.9
    again = Predictor.from_dict(predictor.to_dict())
    assert again.offset == ("ideal", 0.028) and np.array_equal(again.predict(x)[0], predictor.predict(x)[0])
    plain = train_predictor("t", ("glance", "ideal"), x, y, members=1, log_depth=True)
    assert "offset" not in plain.to_dict()  # files of predictors without one read and write as before
    with pytest.raises(ValueError, match="offset"):
        Predictor.from_dict(predictor.to_dict() | {"offset": {"input": "other", "ceiling": 0.028}})
    with pytest.raises(ValueError, match="on log depths"):
        train_predictor("t", ("glance", "ideal"), x, y, offset=("ideal", 0.028))
    # hammering's MB+IM learns on top of the ideal blow; the other tasks' learn their outcome itself
    assert PREDICTOR_SPECS["MB+IM"].offset == ("blow_depth_m", pytest.approx(0.028))
    assert PREDICTOR_SPECS["MB+IM"].offset_bounds
    assert task_specs("lifting_pancake")["MB+IM"].offset is None
    assert "blow_depth_m" not in task_specs("scooping_grains")["MB+IM"].inputs


def test_a_bounding_offset_lets_the_nets_learn_only_a_cost():
    # outcomes above the hand-worked depth (a noisy gain) are learnt as that depth: no prediction exceeds it
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(1e-3, 0.02, 400)])
    y = x[:, 1] * np.where(x[:, 0] > 0.5, 0.5, 1.0 + rng.uniform(0.0, 0.6, 400))
    bounded = train_predictor("t", ("glance", "ideal"), x, y, members=2, log_inputs=("ideal",), log_depth=True,
                              offset=("ideal", 0.028), offset_bounds=True)
    members = bounded.predict_members(x)
    assert (members <= x[:, 1] * (1 + 1e-9)).all()
    assert np.mean(members.mean(axis=0)[x[:, 0] > 0.6] / x[x[:, 0] > 0.6, 1]) < 0.7  # the glance's cost, learnt
    again = Predictor.from_dict(bounded.to_dict())
    assert again.offset_bounds and np.array_equal(again.predict(x)[0], bounded.predict(x)[0])
    unbounded = train_predictor("t", ("glance", "ideal"), x, y, members=1, log_inputs=("ideal",), log_depth=True,
                                offset=("ideal", 0.028))
    assert "bounds" not in unbounded.to_dict()["offset"] and (unbounded.predict(x)[0] > x[:, 1]).any()
    with pytest.raises(ValueError, match="bounds"):
        Predictor.from_dict(bounded.to_dict() | {"offset": {"input": "ideal", "ceiling": 0.028, "bounds": "yes"}})
    with pytest.raises(ValueError, match="offset must name"):
        Predictor.from_dict(bounded.to_dict() | {"offset": "ideal"})
    with pytest.raises(ValueError, match="need an offset"):
        train_predictor("t", ("glance", "ideal"), x, y, log_depth=True, offset_bounds=True)
    with pytest.raises(ValueError, match="need an offset"):
        replace(bounded, offset=None)


def test_a_stopped_offset_ends_the_ideal_depth_where_another_input_says():
    # a part that meets the box first (the clearance, m; 0 or less: it already reaches into it) ends the blow
    rng = np.random.default_rng(5)
    ideal = rng.uniform(1e-3, 0.02, 400)
    clearance = np.where(rng.uniform(size=400) < 0.3, rng.uniform(-0.01, 0.01, 400), 0.028)
    x = np.column_stack([ideal, clearance])
    y = np.minimum(ideal, np.maximum(clearance, 0.0))
    stopped = train_predictor("t", ("ideal", "clearance"), x, y, members=2, log_depth=True,
                              offset=("ideal", 0.028), offset_bounds=True, offset_stop="clearance")
    members = stopped.predict_members(x)
    assert (members <= y * (1 + 1e-9) + 1e-12).all() and (members[:, clearance <= 0] <= 1e-12).all()
    assert stopped.to_dict()["offset"]["stop"] == "clearance"
    assert len(stopped.x_mean) == 1 and stopped.nets[0].w1.shape[1] == 1  # the nets do not read the stop
    again = Predictor.from_dict(stopped.to_dict())
    assert again.offset_stop == "clearance" and np.array_equal(again.predict(x)[0], stopped.predict(x)[0])
    with pytest.raises(ValueError, match="stop"):
        Predictor.from_dict(stopped.to_dict() | {"offset": {"input": "ideal", "ceiling": 0.028, "stop": "other"}})
    with pytest.raises(ValueError, match="not an input"):
        train_predictor("t", ("ideal", "clearance"), x, y, log_depth=True, offset=("ideal", 0.028),
                        offset_stop="other")
    with pytest.raises(ValueError, match="neither a log input"):
        train_predictor("t", ("ideal", "clearance"), x, y, log_depth=True, log_inputs=("clearance",),
                        offset=("ideal", 0.028), offset_stop="clearance")
    with pytest.raises(ValueError, match="other than its depth"):
        Predictor.from_dict(stopped.to_dict() | {"offset": {"input": "ideal", "ceiling": 0.028, "stop": "ideal"}})
    # nets that span every input (as a build that let them read the stop saved them) are refused, not misread
    spanning = stopped.to_dict()
    spanning["scaler"] = spanning["scaler"] | {"x_mean": [0.0, 0.0], "x_scale": [1.0, 1.0]}
    spanning["nets"] = [n | {"w1": [row * 2 for row in n["w1"]]} for n in spanning["nets"]]
    with pytest.raises(ValueError, match="span the 1 inputs"):
        Predictor.from_dict(spanning)
    assert PREDICTOR_SPECS["MB+IM"].offset_stop == "box_clearance_m"
    assert "box_clearance_m" in PREDICTOR_SPECS["MB+IM"].inputs


def test_the_shipped_mbim_stops_its_ideal_blow_at_the_clearance_and_its_nets_do_not_read_it():
    from storage.registry import load_predictor

    shipped = load_predictor("MB+IM", shipped=True)
    assert shipped.offset == PREDICTOR_SPECS["MB+IM"].offset and shipped.offset_bounds
    assert shipped.offset_stop == "box_clearance_m" and shipped.inputs == PREDICTOR_SPECS["MB+IM"].inputs
    assert len(shipped.x_mean) == len(shipped.inputs) - 1 and shipped.nets[0].w1.shape[1] == len(shipped.inputs) - 1
    # the share of its learnt cost it takes was chosen by family folds of its training rows
    assert shipped.cost_share in COST_SHARES and "family folds" in shipped.meta["cost_share_chosen_by"]


def test_a_cost_share_takes_part_of_the_learnt_cost_and_family_folds_choose_it():
    import pyarrow as pa

    from affordance_core.learning import choose_cost_shares

    # the nets learn that a glance halves the hand-worked depth
    rng = np.random.default_rng(6)
    x = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(2e-3, 0.02, 400)])
    y = x[:, 1] * np.where(x[:, 0] > 0.0, 0.5, 1.0)
    whole = train_predictor("t", ("glance", "ideal"), x, y, members=2, log_inputs=("ideal",), log_depth=True,
                            offset=("ideal", 0.028), offset_bounds=True)
    none = replace(whole, cost_share=0.0)
    assert np.allclose(none.predict(x)[0], x[:, 1])  # the hand-worked depth alone
    assert np.array_equal(replace(whole, cost_share=1.0).predict(x)[0], whole.predict(x)[0])
    half = replace(whole, cost_share=0.5)
    again = Predictor.from_dict(half.to_dict())
    assert again.cost_share == 0.5 and np.array_equal(again.predict(x)[0], half.predict(x)[0])
    assert "share" not in whole.to_dict()["offset"]  # files of before read and write as before
    with pytest.raises(ValueError, match="share"):
        Predictor.from_dict(whole.to_dict() | {"offset": whole.to_dict()["offset"] | {"share": 1.5}})
    with pytest.raises(ValueError, match="share"):
        Predictor.from_dict(whole.to_dict() | {"offset": whole.to_dict()["offset"] | {"share": True}})
    # two families, each held out by one fold: where the held-out rows pay the cost the folds take all of it,
    # where they do not, none
    bases = ["spoon_1_3dwh"] * 200 + ["mug_1_3dwh"] * 200
    folds = [replace(whole, meta={"held_out_classes": [family]}) for family in ("spoon", "mug")]

    def table(outcome):
        return pa.table({"base": bases, "task": ["hammering"] * 400, "glance": x[:, 0], "ideal": x[:, 1],
                         "outcome": outcome})

    share, fold_shares, rates = choose_cost_shares(folds, table(y))
    assert (share, fold_shares) == (1.0, [1.0, 1.0]) and set(rates) == {f"{s:g}" for s in COST_SHARES}
    assert rates["1"] > rates["0"]
    assert choose_cost_shares(folds, table(x[:, 1]))[:2] == (0.0, [0.0, 0.0])


def test_the_ensemble_and_each_fold_take_the_share_chosen_for_them(monkeypatch):
    from affordance_core import learning

    rng = np.random.default_rng(7)
    x = np.column_stack([rng.uniform(-1, 1, 100), rng.uniform(2e-3, 0.02, 100)])
    whole = train_predictor("t", ("glance", "ideal"), x, x[:, 1], members=1, log_inputs=("ideal",),
                            log_depth=True, offset=("ideal", 0.028), offset_bounds=True, meta={"fold": None})
    group = [whole] + [replace(whole, name=f"t@fold{k}", meta={"fold": k}) for k in range(2)]
    monkeypatch.setattr(learning, "choose_cost_shares", lambda folds, table, where: (0.5, [0.25, 0.75], {"0.5": 0.9}))
    chosen = learning.with_cost_shares(group, None, "d", "2 family folds of dataset d")
    assert [p.cost_share for p in chosen] == [0.5, 0.25, 0.75] and [p.name for p in chosen] == [p.name for p in group]
    assert all(p.meta["cost_share_chosen_by"] == "2 family folds of dataset d" for p in chosen)
    with pytest.raises(ValueError, match="fold ensembles"):
        learning.with_cost_shares(group[:1], None, "d", "")  # no folds to choose on
    with pytest.raises(ValueError, match="fold ensembles"):
        learning.with_cost_shares(group[1:], None, "d", "")  # no ensemble first

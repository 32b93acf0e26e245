"""One labelled tool judged for a task: every predictor (the fold that never saw its family), the simulator, the
baselines."""

from __future__ import annotations

import time
import warnings

from affordance_core.assembly import NATURAL_PAIRS, tool_pairs
from affordance_core.evaluation import IDEAL_BLOW, LabelledTool, mass_category, tool_class, tool_family
from affordance_core.io import load_tool
from affordance_core.predictor import Predictor
from affordance_core.mass import tool_mass
from affordance_core.scoring import best_pair, deepest, predict_pairs, simulate_pairs
from affordance_core.strike import ideal_score_m
from affordance_core.task import DEFAULT_TASK, get_task
from affordance_core.tools import BUILTIN_TOOLS


def choose_predictor(predictors: list[Predictor], cls: str) -> tuple[Predictor, bool]:
    """Of a predictor and its fold ensembles, the one that never saw ``cls``'s family, and whether it never did.

    ``predictors``: one name's stored predictor first, then its folds. When no
    fold holds ``cls`` out, the full predictor is used, and the second value is
    False if it trained on a ToolWeb tool of the same family (its bases say).
    """
    for fold in predictors[1:]:
        if cls in fold.meta.get("held_out_classes", []):
            return fold, True
    seen = {tool_family(b) for b in predictors[0].meta.get("bases", []) if b not in BUILTIN_TOOLS}
    return predictors[0], tool_family(cls) not in seen


def judge_tool(tool: LabelledTool, predictors: dict[str, list[Predictor]], primary: str,
               n_trials: int = 10, n_pairs: int = NATURAL_PAIRS, task: str = DEFAULT_TASK) -> dict:
    """Every judge's category (and ``task``'s outcome) for one tool held by its ``n_pairs`` most plausible
    pairs: each predictor (of ``task``) at its best of them, the simulator at its."""
    started = time.perf_counter()
    cls = tool_class(tool.path.name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # re-estimated normals: the data's, not the user's concern here
        try:
            cloud = load_tool(tool.path)
            pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=tool.mass_kg), max_pairs=n_pairs, task=task)
        except ValueError as err:  # ToolInputError among them: this tool is reported, the rest go on
            return {"tool": tool.path.stem, "error": f"{tool.path}: {err}"}
    chosen = {name: choose_predictor(group, cls) for name, group in predictors.items()}
    predictions = predict_pairs(pairs, [p for p, _ in chosen.values()])
    judges, held_out = {}, {}
    for name, (predictor, unseen) in chosen.items():
        pair = best_pair(predictions, predictor.name)
        p = predictions[pair][predictor.name]
        judges[name] = {**p.to_dict(), "grasp_part": pair[0], "action_part": pair[1], "model": predictor.name}
        held_out[name] = unseen
    world = get_task(task)
    results = simulate_pairs(pairs, n_trials, world)
    sim_pair = deepest(results)
    judges["simulator"] = {world.key: results[sim_pair].score, "category": results[sim_pair].category,
                           "grasp_part": sim_pair[0], "action_part": sim_pair[1]}
    if task == DEFAULT_TASK:  # the deepest of the pairs tried, as the simulator's
        ideal = {pair: ideal_score_m(model) for pair, model in pairs.models.items()}
        pair = max(ideal, key=ideal.get)
        judges[IDEAL_BLOW] = {world.key: ideal[pair], "category": world.category(ideal[pair]),
                              "grasp_part": pair[0], "action_part": pair[1]}
    base = chosen[primary][0].meta.get("baselines", {})
    judges["majority"] = {"category": int(base.get("majority_category", 1))}
    judges["mass-only"] = {"category": mass_category(tool.mass_kg, base.get("mass_thresholds_kg", [0, 0, 0]))}
    top = judges[primary]
    return {"tool": cloud.name, "file": tool.path.name, "class": cls, "mass_kg": tool.mass_kg,
            "rating": tool.rating, "segmented": pairs.segmented, "parts": len(pairs.cloud.part_labels),
            "pairs_tried": len(pairs.models), "grasp_part": top["grasp_part"], "action_part": top["action_part"],
            "class_held_out": held_out, "judges": judges, "seconds": time.perf_counter() - started}

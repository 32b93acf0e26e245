"""Commands that judge one tool: simulate its blows in MuJoCo, or score it with the predictors."""

from __future__ import annotations

import time
from pathlib import Path

import click

from affordance.cli.app import cli
from affordance.cli.options import (TOOL_HELP, both_labels_or_neither, emit, json_option, label_options, load_tool,
                                    mass_options, points_option, predictor_names_option, resegment_option,
                                    store_option, task_option, tool_mass, trials_option, units_options)
from affordance_core.task import DEFAULT_TASK, get_task, task_spec

_PAIRS_HELP = ("without labels: 1 holds the tool by its most plausible pair; N keeps each predictor's best "
               "(deepest) of the N most plausible (0: every ordered pair of the 4 largest parts)")


def _simulated(task, pairs, mass, n_trials: int, labels_given: bool, frames_dir: Path | None,
               mjcf_path: Path | None) -> dict:
    """The simulate command's result: every pair's trials, the best pair's in full; frames and MJCF written."""
    from affordance_core.io import atomic_path
    from affordance_core.scoring import deepest, pair_choice, simulate_pairs, trial_seed

    results = simulate_pairs(pairs, n_trials, task)
    best = deepest(results)
    model, result = pairs.models[best], results[best]
    scene = task.build_scene(model) if mjcf_path is not None or frames_dir is not None else None
    if mjcf_path is not None:
        with atomic_path(mjcf_path) as tmp:
            tmp.write_text(scene.xml(), encoding="utf-8")
    score_key = f"{task.aggregate}_{task.unit}"
    summary = {"tool": pairs.cloud.name, **({} if task.name == DEFAULT_TASK else {"task": task.name}),
               **result.to_dict(), "grasp_part": best[0], "action_part": best[1],
               "pair_choice": pair_choice(len(results), labels_given=labels_given),
               "pairs": [{"grasp_part": g, "action_part": a, score_key: r.score, "category": r.category}
                         for (g, a), r in results.items()],
               **mass.to_dict(), "mass_kg": model.mass_kg, "sim_version": task.sim_version}
    if frames_dir is not None:
        from affordance_core.frames import render_trial_frames

        setup = task.trial_setup(trial_seed(pairs.cloud.name, best, task), 0, scene.params)
        _, frames = render_trial_frames(task, scene, setup, frames_dir)
        if frames:
            summary["frames"] = [str(f) for f in frames]
    return summary


def _print_simulated(task, summary: dict, frames_dir: Path | None, mjcf_path: Path | None) -> None:
    unit, key = task.display[1], f"{task.aggregate}_{task.unit}"
    outcomes, score = summary[f"trials_{task.unit}"], summary[key]
    click.echo(f"{summary['tool']}: {task.outcome} ({task.aggregate} of {len(outcomes)} trials) {task.shown(score)}, "
               f"category {summary['category']}; grasp part {summary['grasp_part']}, action part "
               f"{summary['action_part']}, {summary['pair_choice']} (mass {summary['mass_kg']:.3f} kg, "
               f"{summary['mass_source']})")
    shown = (task.number(v, task.trial_decimals) for v in outcomes)
    click.echo(f"  trials ({unit}): " + " ".join(v if s == "ok" else s for v, s in zip(shown, summary["trial_status"])))
    if len(summary["pairs"]) > 1:
        click.echo(f"  pairs (grasp->action: {task.aggregate} {unit}): " + ", ".join(
            f"{p['grasp_part']}->{p['action_part']}: {task.number(p[key])}" for p in summary["pairs"]))
    if "frames" in summary:
        click.echo(f"  wrote {len(summary['frames'])} frames to {frames_dir}")
    if mjcf_path is not None:
        click.echo(f"  wrote {mjcf_path}")


@cli.command(help=f"Simulate a person using TOOL for a task in MuJoCo (hammering a nail by default): ten "
                  f"randomised trials and their mode (lifting: their mean). Without --grasp-label and "
                  f"--action-label the tool is held by its most plausible (grasp, action) pair (--pairs N: the "
                  f"best of the N most plausible); an unlabelled file is segmented first. TOOL is {TOOL_HELP}.")
@click.argument("tool")
@task_option
@label_options()
@mass_options
@trials_option
@click.option("--pairs", "n_pairs", default=1, show_default=True, type=click.IntRange(0, 132),
              help="without labels: 1 holds the tool by its most plausible (grasp, action) pair, as a person would; "
                   "N reports the deepest of the N most plausible (0: every ordered pair of the 4 largest parts; "
                   "a one-part tool is cut in two halves)")
@resegment_option
@points_option()
@click.option("--frames", "frames_dir", type=click.Path(file_okay=False, path_type=Path),
              help="write PNG frames of the best pair's first trial here")
@click.option("--mjcf", "mjcf_path", type=click.Path(dir_okay=False, path_type=Path),
              help="write the best pair's MuJoCo world (MJCF) here")
@units_options
@json_option()
def simulate(tool: str, task_name: str, grasp_label: int | None, action_label: int | None, mass_kg: float | None,
             material: str | None, n_trials: int, n_pairs: int, resegment: bool, points: int,
             frames_dir: Path | None, mjcf_path: Path | None, units: str, scale: float | None,
             as_json: bool) -> None:
    from affordance_core.assembly import tool_pairs

    started = time.perf_counter()
    task = get_task(task_name)
    both_labels_or_neither(grasp_label, action_label)
    loaded = load_tool(tool, points, units=units, scale=scale)
    mass = tool_mass(loaded, mass_kg, material)
    pairs = tool_pairs(loaded, mass, grasp_label=grasp_label, action_label=action_label, resegment=resegment,
                       max_pairs=n_pairs or None, task=task_name)
    summary = _simulated(task, pairs, mass, n_trials, grasp_label is not None, frames_dir, mjcf_path)
    emit(summary | {"seconds": time.perf_counter() - started}, as_json,
         lambda s: _print_simulated(task, s, frames_dir, mjcf_path))


def _scored(pairs, mass, loaded_predictors, labels_given: bool) -> tuple[dict, str]:
    """The score command's result (each predictor's deepest pair, and the pair the primary one holds) and
    the primary predictor's name."""
    from affordance_core.scoring import best_pair, pair_choice, predict_pairs, primary_predictor

    predictions = predict_pairs(pairs, loaded_predictors)
    primary = primary_predictor([p.name for p in loaded_predictors])
    chosen = best_pair(predictions, primary)
    result = {"tool": pairs.cloud.name, "grasp_part": chosen[0], "action_part": chosen[1],
              **mass.to_dict(), "mass_kg": pairs.models[chosen].mass_kg, "segmented": pairs.segmented,
              "pairs_tried": len(pairs.models),
              "pair_choice": pair_choice(len(pairs.models), labels_given=labels_given),
              "predictions": {}}
    for p in loaded_predictors:
        pair = best_pair(predictions, p.name)
        result["predictions"][p.name] = {**predictions[pair][p.name].to_dict(), "grasp_part": pair[0],
                                         "action_part": pair[1]}
    return result, primary


def _print_scored(spec, result: dict, primary: str) -> None:
    """The score command's lines, outcomes as people read them (``spec``: the task's ``TaskSpec``)."""
    from affordance_core.categories import CATEGORY_NAMES

    best_for = f", best for {primary}" if result["pairs_tried"] > 1 else ""
    click.echo(f"{result['tool']}: grasp part {result['grasp_part']}, action part {result['action_part']} "
               f"({result['pair_choice']}{best_for}; mass {result['mass_kg']:.3f} kg, {result['mass_source']}"
               f"{'; segmented automatically' if result['segmented'] else ''})")
    for name, p in result["predictions"].items():
        shown = f"{spec.shown(p[spec.key], 1):>9} +- {spec.number(p[f'std_{spec.unit}'], 1)}"
        click.echo(f"  {name:<6} {shown}  category {p['category']} ({CATEGORY_NAMES[p['category']]}), "
                   f"pair {p['grasp_part']}->{p['action_part']}")
    if "ideal_blow" in result:
        blow = result["ideal_blow"]
        click.echo(f"  {'ideal':<6} {spec.shown(blow[spec.key], 1):>9}         category {blow['category']} "
                   f"({CATEGORY_NAMES[blow['category']]}), the blow worked out by hand at the pair held"
                   f"{'' if blow['box_clearance_m'] > 0 else ', a part meeting the box first'}")
    click.echo(f"  {result['seconds']:.2f} s")


@cli.command(help=f"Predict how well TOOL does a task (hammering a nail by default): segment it if unlabelled, "
                  f"hold it by its most plausible (grasp, action) pair (--pairs N: each predictor's best of N). "
                  f"Another task's predictor is the MB+IM trained on its dataset (affordance generate --task T, "
                  f"then affordance train --dataset T). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@task_option
@mass_options
@predictor_names_option
@label_options(grasp_help="label of the part held (with --action-label: only that pair)")
@click.option("--pairs", "n_pairs", default=1, show_default=True, type=click.IntRange(0, 132), help=_PAIRS_HELP)
@resegment_option
@points_option()
@store_option
@units_options
@json_option()
def score(tool: str, task_name: str, mass_kg: float | None, material: str | None, names: tuple[str, ...],
          grasp_label: int | None, action_label: int | None, n_pairs: int, resegment: bool, points: int,
          store: Path | None, units: str, scale: float | None, as_json: bool) -> None:
    from affordance_core.assembly import tool_pairs
    from storage.registry import task_predictors

    started = time.perf_counter()
    both_labels_or_neither(grasp_label, action_label)
    spec = task_spec(task_name)  # the task's world (MuJoCo) is not imported: scoring starts quickly
    predictors = task_predictors(names, task_name, store)
    loaded = load_tool(tool, points, units=units, scale=scale)
    mass = tool_mass(loaded, mass_kg, material)
    pairs = tool_pairs(loaded, mass, grasp_label=grasp_label, action_label=action_label, resegment=resegment,
                       max_pairs=n_pairs or None, task=task_name)
    result, primary = _scored(pairs, mass, predictors, labels_given=grasp_label is not None)
    if task_name == DEFAULT_TASK:  # beside the predictors, the blow worked out by hand at the pair held
        from affordance_core.strike import ideal_score_and_clearance_m

        depth_m, clearance_m = ideal_score_and_clearance_m(pairs.models[(result["grasp_part"], result["action_part"])])
        result["ideal_blow"] = {"depth_m": depth_m, "category": spec.category(depth_m),
                                "box_clearance_m": clearance_m}
    else:  # hammering's output is as it was before there were other tasks
        result = {"tool": result["tool"], "task": task_name, **result}
    emit(result | {"seconds": time.perf_counter() - started}, as_json, lambda r: _print_scored(spec, r, primary))


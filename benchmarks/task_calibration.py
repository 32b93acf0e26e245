"""Calibrate a task's category edges on ToolWeb's ratings for it, by leave-one-family-out cross-validation.

Every ToolWeb tool rated for the task (labelled clouds as they are, unlabelled
ones segmented with ``auto``) is fitted, given its measured mass, held by its
most plausible (grasp, action) pair and simulated with ten trials; the trials'
score (the task's aggregate: their mode, lifting's mean) is its outcome
(``affordance simulate TOOL --task NAME`` gives the same).
The physics comes from the task's world (``affordance_core/<task>.py``); the
calibrated constants are the three category edges of the outcome, chosen
from a grid, and, for a task whose outcome has a constant of its own
(``Task.outcome_choices``: lifting's height of "lifted clear") or whose world
has one (``Task.world_choices``: every tool simulated in each candidate
world; scooping's has one since version 6), that constant from its candidates, chosen with the
edges: for each tool family
(``evaluation.tool_family``) the choice with the best exact agreement on all
the other families (ties: lower mean category difference, then the earlier
candidate and lower edges), and the held-out family is judged with it.
The figures quoted are those held-out ones; the edges chosen on all families,
those the task ships with, are printed beside them; OUT (JSON) and OUT with
``.md`` (a page, per family and per tool) are written. The simulations are
kept in ``--cache`` (one JSON line per tool), so a rerun positions every tool again and simulates only
those whose positioned tool (``rows.base_key``), rating or MuJoCo changed.

A candidate world (not shipped) is calibrated with ``--scene FIELD=VALUE``, a
change made to every candidate world (a task with ``Task.world_choices``),
and ``--world NAME`` to keep only the named ones; give it its own ``--out``.
A world whose design was chosen on ``benchmarks/scooping_world.py``'s panel
(the first K tools of each family, by name) is also judged on the tools
outside it with ``--outside-panel K``: the held-out figures on tools that
chose nothing.

    PYTHONPATH=. python benchmarks/task_calibration.py --task scooping_grains --scene level_in_grains=false \
        --world "box 7 grains wide" --out /tmp/version5.json

    PYTHONPATH=. python benchmarks/task_calibration.py --task scooping_grains --outside-panel 2 \
        --out benchmarks/scooping_calibration.json
    PYTHONPATH=. python benchmarks/task_calibration.py --task lifting_pancake --out benchmarks/lifting_calibration.json
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.evaluation import read_labels, tool_class, tool_family  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.rows import base_key  # noqa: E402
from affordance_core.scoring import trial_seed  # noqa: E402
from affordance_core.task import get_task  # noqa: E402
from affordance_core.trials import AGGREGATES  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
EDGE_GRID = {"scooping_grains": (0.5, 1.5, 2.5, 3.5, 5.5, 8.5, 12.5, 16.5, 20.5, 25.5, 30.5,
                                     40.5, 60.5),
             "lifting_pancake": (0.025, 0.075, 0.125, 0.175, 0.275, 0.375, 0.475, 0.575, 0.675, 0.775, 0.875)}
"""Candidate edges per task, in its unit, halfway between the score's bins (a whole number of grains; a share in
steps of 5%). Scooping's grid reaches 60.5 since version 7, whose box, 5 grains deep, fills a bowl with 20-100."""


def _choices(task) -> dict:
    """The task's calibrated alternatives (``Task.outcome_choices`` or ``Task.world_choices``), by name; {} for
    none."""
    return task.outcome_choices or task.world_choices or {}


def candidate_task(task_name: str, scene: dict | None = None, worlds: list[str] | None = None):
    """The task with ``scene``'s changes (field -> value) made to each of its candidate worlds and only the
    ``worlds`` named kept (all when None); a task without world choices takes neither."""
    task = get_task(task_name)
    if not scene and not worlds:
        return task
    if not task.world_choices:
        raise ValueError(f"task {task_name} has no candidate worlds to change (--scene, --world)")
    unknown = sorted(set(worlds or ()) - set(task.world_choices))
    if unknown:
        raise ValueError(f"no candidate world {', '.join(map(repr, unknown))}: "
                         f"{', '.join(map(repr, task.world_choices))}")
    return dataclasses.replace(task, world_choices={
        name: dataclasses.replace(params, **(scene or {})) for name, params in task.world_choices.items()
        if worlds is None or name in worlds})


def scene_change(text: str, task_name: str) -> tuple[str, object]:
    """``FIELD=VALUE`` (VALUE as JSON: 5, 0.4, true) as a change to the task's world, or a ValueError."""
    field, sep, value = text.partition("=")
    world = next(iter((get_task(task_name).world_choices or {}).values()), None)
    names = {f.name for f in dataclasses.fields(world)} if world is not None else set()
    if not sep or field not in names:
        raise ValueError(f"--scene {text!r}: expected FIELD=VALUE, FIELD one of the world's "
                         f"({', '.join(sorted(names)) or 'none'})")
    try:
        return field, json.loads(value)
    except json.JSONDecodeError:
        raise ValueError(f"--scene {text!r}: {value!r} is not a JSON value (5, 0.4, true, null)") from None


def simulate_tool(job: tuple) -> dict:
    """One tool's trials held by its most plausible pair for the task: outcomes, statuses, score. A ``cached``
    row of the same positioned tool (``rows.base_key``: its pair, fits, mass and the simulator's version), the
    same rating, the same MuJoCo and the same ``scene`` changes is returned as it is (marked ``reused``): trials
    repeat exactly only so."""
    task_name, path, mass_kg, rating, n_trials, cached, scene, worlds = job
    task = candidate_task(task_name, scene, worlds)
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cloud = load_tool(path)
            pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), max_pairs=1, task=task_name)
        except ValueError as err:
            return {"file": path.stem, "tool": path.stem, "error": str(err)}
    (pair, model), = pairs.models.items()
    key = base_key(model, task_name)
    if cached is not None and (cached.get("base_key"), cached.get("mujoco"), cached["rating"],
                               sorted(cached.get("choices", ())), cached.get("scene", {})) == (
            key, mujoco.__version__, rating, sorted(_choices(task)), scene or {}):
        return {**cached, "reused": True}
    seed = trial_seed(pairs.cloud.name, pair, task)
    if task.world_choices:
        # The first world is the shipped one: its trials are the row's outcomes.
        runs = {name: task.simulate(model, n_trials, seed=seed, params=params)
                for name, params in task.world_choices.items()}
        result = next(iter(runs.values()))
        choices = {name: list(run.outcomes) for name, run in runs.items()}
    else:
        result = task.simulate(model, n_trials, seed=seed)
        choices = ({name: [float(outcome(t)) for t in result.trials] for name, outcome in task.outcome_choices.items()}
                   if task.outcome_choices else None)
    return {"file": path.stem, "tool": pairs.cloud.name, "class": tool_class(path.name),
            "family": tool_family(path.name),
            "mass_kg": mass_kg, "rating": rating, "segmented": pairs.segmented, "pair": list(pair),
            "base_key": key, "mujoco": mujoco.__version__,
            "outcomes": list(result.outcomes), "statuses": list(result.statuses), "score": result.score,
            "aggregate": result.aggregate,
            "sim_version": task.sim_version, "seconds": time.perf_counter() - started,
            **({"choices": choices} if choices else {}), **({"scene": scene} if scene else {})}


def categories(modes: np.ndarray, edges: tuple[float, ...]) -> np.ndarray:
    return 1 + np.sum(modes[:, None] > np.asarray(edges)[None, :], axis=1)


def scores(cats: np.ndarray, ratings: np.ndarray) -> dict:
    return {"exact": float(np.mean(cats == ratings)), "within_one": float(np.mean(abs(cats - ratings) <= 1)),
            "mean_abs_diff": float(np.mean(abs(cats - ratings))), "bias": float(np.mean(cats - ratings))}


def choose(modes_by: dict[str, np.ndarray], ratings: np.ndarray, grid: tuple[float, ...],
           rows: np.ndarray) -> tuple[str, tuple[float, ...]]:
    """The outcome (of ``modes_by``'s, in order) and increasing edges closest to the ``rows``' ratings: exact
    agreement, then mean difference, then the earlier outcome and the lower edges."""
    best = None
    for rank, (name, modes) in enumerate(modes_by.items()):
        for edges in itertools.combinations(grid, 3):
            s = scores(categories(modes[rows], edges), ratings[rows])
            key = (-s["exact"], s["mean_abs_diff"], rank, edges, name)
            best = key if best is None or key < best else best
    return best[4], best[3]


def _spearman(modes: np.ndarray, ratings: np.ndarray) -> float:
    return float(spearmanr(modes, ratings).statistic) if np.ptp(modes) > 0 else float("nan")


def judge(task, ok: list[dict], trials: int, grid: tuple[float, ...], panel: set[str] | None = None) -> dict:
    """Held-out-family and in-sample agreement of simulated tools (cache rows) with their ratings. A task with
    outcome or world choices (``Task.outcome_choices``, ``Task.world_choices``) has the choice made with the edges,
    on the same folds. With a ``panel`` (files), the held-out figures are also given on the tools outside it."""
    aggregate = AGGREGATES[task.aggregate]
    # Each score from the trials themselves, by the task's aggregate: a cache keeps the trials' outcomes.
    modes_by = ({name: np.array([aggregate(r["choices"][name], task.bin_width, trials) for r in ok])
                 for name in _choices(task)} if _choices(task)
                else {"": np.array([aggregate(r["outcomes"], task.bin_width, trials) for r in ok])})
    ratings = np.array([r["rating"] for r in ok])
    families = np.array([r["family"] for r in ok])
    held_out, held_out_modes = np.zeros(len(ok), int), np.zeros(len(ok))
    chosen_for = {}
    for family in sorted(set(families)):
        inside = families == family
        name, edges = choose(modes_by, ratings, grid, ~inside)
        chosen_for[family] = (name, edges)
        held_out_modes[inside] = modes_by[name][inside]
        held_out[inside] = categories(held_out_modes[inside], edges)
    on_all_name, on_all = choose(modes_by, ratings, grid, np.ones(len(ok), bool))
    modes = modes_by[on_all_name]
    majority = int(np.bincount(ratings).argmax())
    summary = {"task": task.name, "unit": task.unit, "aggregate": task.aggregate, "sim_version": task.sim_version,
               "tools": len(ok),
               "trials": trials, "edge_grid": list(grid), "outcome_grid": [n for n in modes_by if n],
               "choice_of": "world" if task.world_choices else "outcome",
               "held_out_family": {**scores(held_out, ratings), "spearman": _spearman(held_out_modes, ratings)},
               "in_sample": {**scores(categories(modes, on_all), ratings), "spearman": _spearman(modes, ratings)},
               "majority_class": {"category": majority, "exact": float(np.mean(ratings == majority))},
               **({"held_out_outside_panel": _outside(ok, panel, held_out, held_out_modes, ratings, majority)}
                  if panel is not None else {}),
               "chosen_outcome_on_all": on_all_name, "chosen_on_all": list(on_all),
               "chosen_per_family": {f: list(e) for f, (_, e) in chosen_for.items()},
               "chosen_outcome_per_family": {f: n for f, (n, _) in chosen_for.items()},
               "per_tool": [{"tool": r["tool"], "family": r["family"], "rating": r["rating"], "score": float(m),
                             "held_out_score": float(h), "held_out_category": int(c)}
                            for r, m, h, c in zip(ok, modes, held_out_modes, held_out)],
               "date": time.strftime("%Y-%m-%d")}
    return summary


def _outside(ok: list[dict], panel: set[str], held_out: np.ndarray, modes: np.ndarray, ratings: np.ndarray,
             majority: int) -> dict:
    outside = np.array([r["file"] not in panel for r in ok])
    return {**scores(held_out[outside], ratings[outside]), "spearman": _spearman(modes[outside], ratings[outside]),
            "tools": int(outside.sum()), "majority_class_exact": float(np.mean(ratings[outside] == majority))}


def panel_tools(labelled: list, per_family: int) -> list:
    """``benchmarks/scooping_world.py``'s panel: the first ``per_family`` rated tools of each family by name."""
    seen, chosen = {}, []
    for tool in sorted(labelled, key=lambda t: t.path.stem.lower()):
        family = tool_family(tool.path.name)
        if seen.get(family, 0) < per_family:
            seen[family] = seen.get(family, 0) + 1
            chosen.append(tool)
    return chosen


def markdown(summary: dict) -> str:
    """The calibration as a page: overall held out and in sample, then per family and per tool."""
    cv, ins, unit = summary["held_out_family"], summary["in_sample"], summary["unit"]
    score = summary["aggregate"]
    lines = [f"# {summary['task']} calibration on ToolWeb: leave-one-family-out", "",
             f"Command: `{summary['command']}` ({summary['date']}, simulator version {summary['sim_version']})", "",
             f"{summary['tools']} rated ToolWeb tools, each held by its most plausible (grasp, action) pair, "
             f"{summary['trials']} trials each. Calibrated: the three category edges of the {score} ({unit}), from "
             f"{', '.join(f'{e:g}' for e in summary['edge_grid'])}; for each family they are chosen on the "
             f"others. Chosen on all families: **{', '.join(f'{e:g}' for e in summary['chosen_on_all'])} {unit}**."
             + (f" The {summary['choice_of']} is chosen with them, from {', '.join(summary['outcome_grid'])}: on "
                f"all families **{summary['chosen_outcome_on_all']}**; the {score} below is under it, each family's "
                "held-out categories under the one chosen on the others." if summary["outcome_grid"] else ""),
             "", "| measure | held-out family | in sample |", "| --- | --- | --- |",
             f"| exact agreement with human ratings | **{cv['exact']:.0%}** | {ins['exact']:.0%} |",
             f"| within one category | {cv['within_one']:.0%} | {ins['within_one']:.0%} |",
             f"| mean absolute category difference | {cv['mean_abs_diff']:.2f} | {ins['mean_abs_diff']:.2f} |",
             f"| bias (category - rating) | {cv['bias']:+.2f} | {ins['bias']:+.2f} |",
             f"| Spearman, {score} vs rating | **{cv['spearman']:.2f}** | {ins['spearman']:.2f} |",
             f"| majority class (category {summary['majority_class']['category']}) | "
             f"{summary['majority_class']['exact']:.0%} | |"]
    if "held_out_outside_panel" in summary:
        out = summary["held_out_outside_panel"]
        lines += ["", f"Held out, on the {out['tools']} tools outside the panel the world's design was chosen on: "
                  f"exact **{out['exact']:.0%}** (the majority class: {out['majority_class_exact']:.0%}), within one "
                  f"{out['within_one']:.0%}, mean difference {out['mean_abs_diff']:.2f}, Spearman "
                  f"**{out['spearman']:.2f}**."]
    lines += ["", "## Per family", "",
             f"| family | tools | edges chosen on the others ({unit}) | held-out exact | in-sample exact | "
             f"categories held out | human ratings | {score} {unit} (min-max) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    on_all = summary["chosen_on_all"]
    for family, edges in summary["chosen_per_family"].items():
        rows = [r for r in summary["per_tool"] if r["family"] == family]
        if summary["outcome_grid"]:
            edges = [*edges, summary["chosen_outcome_per_family"][family]]
        ratings = np.array([r["rating"] for r in rows])
        held = np.array([r["held_out_category"] for r in rows])
        modes = np.array([r["score"] for r in rows], float)
        lines.append(f"| {family} | {len(rows)} | {', '.join(e if isinstance(e, str) else f'{e:g}' for e in edges)} | "
                     f"{np.mean(held == ratings):.0%} | {np.mean(categories(modes, on_all) == ratings):.0%} | "
                     f"{''.join(map(str, held))} | {''.join(map(str, ratings))} | {modes.min():g}-{modes.max():g} |")
    lines += ["", "## Per tool (held out)", "", f"| tool | {score} {unit} | category | rating |",
              "| --- | --- | --- | --- |"]
    lines += [f"| {r['tool']} | {r['score']:g} | {r['held_out_category']} | {r['rating']} |"
              for r in summary["per_tool"]]
    if summary["failed"]:
        lines += ["", "Not simulated: " + "; ".join(f"{r['file']} ({r['error']})" for r in summary["failed"])]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="scooping_grains", choices=sorted(EDGE_GRID))
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cache", type=Path, default=None, help="JSON lines of simulated tools (default: OUT.jsonl)")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--limit", type=int, default=None, help="only the first N tools (for a quick look)")
    parser.add_argument("--judge-only", action="store_true", help="simulate nothing: judge the cached tools")
    parser.add_argument("--scene", action="append", default=[], metavar="FIELD=VALUE",
                        help="a change to every candidate world, e.g. level_in_grains=true (repeatable)")
    parser.add_argument("--world", action="append", default=None, metavar="NAME",
                        help="keep only this candidate world, e.g. 'box 7 grains wide' (repeatable)")
    parser.add_argument("--outside-panel", type=int, default=None, metavar="K",
                        help="also judge the tools outside scooping_world.py's panel of the first K per family")
    args = parser.parse_args()
    try:
        scene = dict(scene_change(text, args.task) for text in args.scene)
        task = candidate_task(args.task, scene, args.world)
    except ValueError as err:
        parser.exit(2, f"task_calibration: {err}\n")
    cache = args.cache or args.out.with_suffix(".jsonl")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labelled, unmatched = read_labels(args.toolweb / task.ratings_csv, args.toolweb)
    labelled = labelled[: args.limit] if args.limit else labelled
    done = {}
    if cache.exists():
        for line in cache.read_text().splitlines():
            row = json.loads(line)
            # The simulator's version is in the row's base_key, which simulate_tool checks.
            if len(row.get("outcomes", ())) == args.trials and (not _choices(task) or "choices" in row) \
                    and row.get("scene", {}) == scene:
                done[row["file"]] = row
    # Every tool is positioned again (the hold can change with the code); simulate_tool keeps a cached row only
    # for the same positioned tool, rating and MuJoCo.
    jobs = [] if args.judge_only else [(task.name, t.path, t.mass_kg, t.rating, args.trials, done.get(t.path.stem),
                                        scene, args.world) for t in labelled]
    started = time.perf_counter()
    failed = []
    with multiprocessing.get_context("fork").Pool(args.workers) as pool, cache.open("a") as out:
        for row in pool.imap_unordered(simulate_tool, jobs, chunksize=1):
            if "error" in row:
                failed.append(row)
                done.pop(row["file"], None)  # a tool that no longer pairs is not judged by an old row
                continue
            if row.pop("reused", False):
                continue
            done[row["file"]] = row
            out.write(json.dumps(row) + "\n")
            out.flush()
            print(f"{row['tool']}: {task.aggregate} {row['score']:g} {task.unit}, rating {row['rating']} "
                  f"({row['seconds']:.0f} s)", flush=True)
    wall = time.perf_counter() - started
    wanted = {t.path.stem for t in labelled}
    ok = sorted((r for r in done.values() if r["file"] in wanted), key=lambda r: r["tool"].lower())
    panel = None if args.outside_panel is None else {t.path.stem for t in panel_tools(labelled, args.outside_panel)}
    summary = judge(task, ok, args.trials, EDGE_GRID[task.name], panel)
    candidate = "".join(f" --scene {text}" for text in args.scene)
    candidate += "".join(f" --world '{w}'" for w in args.world or ())
    candidate += f" --outside-panel {args.outside_panel}" if args.outside_panel is not None else ""
    summary.update(failed=failed, unmatched_label_rows=unmatched, wall_s=wall, scene=scene,
                   command=f"PYTHONPATH=. python benchmarks/task_calibration.py --task {task.name}{candidate} "
                           f"--out {args.out}")
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(summary, indent=1) + "\n")
    with atomic_path(args.out.with_suffix(".md")) as tmp:
        tmp.write_text(markdown(summary))
    cv = summary["held_out_family"]
    print(f"{task.name}: {len(ok)} tools; held-out family exact {cv['exact']:.0%}, within one "
          f"{cv['within_one']:.0%}, mean diff {cv['mean_abs_diff']:.2f}, Spearman {cv['spearman']:.2f}; edges chosen "
          f"on all {summary['chosen_on_all']} {task.unit}; majority class {summary['majority_class']['exact']:.0%}")


if __name__ == "__main__":
    main()

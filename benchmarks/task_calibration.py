"""Calibrate a task's category edges on ToolWeb's ratings for it, by leave-one-family-out cross-validation.

Every ToolWeb tool rated for the task (labelled clouds as they are, unlabelled
ones segmented with ``auto``) is fitted, given its measured mass, held by its
most plausible (grasp, action) pair and simulated with ten trials; the trials'
mode is its outcome (``affordance simulate TOOL --task NAME`` gives the same).
The physics comes from the task's world (``affordance_core/<task>.py``); the
only calibrated constants are the three category edges of the outcome, chosen
from a grid: for each tool family (``evaluation.tool_family``) the edges with
the best exact agreement on all the other families (ties: lower mean category
difference, then lower edges), and the held-out family is judged with them.
The figures quoted are those held-out ones; the edges chosen on all families,
those the task ships with, are printed beside them; OUT (JSON) and OUT with
``.md`` (a page, per family and per tool) are written. The simulations are
kept in ``--cache`` (one JSON line per tool), so a rerun only judges.

    PYTHONPATH=. python benchmarks/task_calibration.py --task scooping_grains --out benchmarks/scooping_calibration.json
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.evaluation import read_labels, tool_class, tool_family  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.scoring import trial_seed  # noqa: E402
from affordance_core.task import get_task  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
EDGE_GRID = {"scooping_grains": (0.5, 1.5, 2.5, 3.5, 5.5, 8.5, 12.5, 16.5, 20.5, 25.5, 30.5),
             "lifting_pancake": (0.025, 0.075, 0.125, 0.175, 0.275, 0.375, 0.475, 0.575, 0.675, 0.775, 0.875)}
"""Candidate edges per task, in its unit, halfway between the mode's bins (a whole number of grains; a share in
steps of 5%)."""


def simulate_tool(job: tuple) -> dict:
    """One tool's trials held by its most plausible pair: outcomes, statuses, mode."""
    task_name, path, mass_kg, rating, n_trials = job
    task = get_task(task_name)
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cloud = load_tool(path)
            pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), max_pairs=1)
        except ValueError as err:
            return {"file": path.stem, "tool": path.stem, "error": str(err)}
    (pair, model), = pairs.models.items()
    result = task.simulate(model, n_trials, seed=trial_seed(pairs.cloud.name, pair, task))
    return {"file": path.stem, "tool": pairs.cloud.name, "class": tool_class(path.name), "family": tool_family(path.name),
            "mass_kg": mass_kg, "rating": rating, "segmented": pairs.segmented, "pair": list(pair),
            "outcomes": list(result.outcomes), "statuses": list(result.statuses), "mode": result.mode,
            "sim_version": task.sim_version, "seconds": time.perf_counter() - started}


def categories(modes: np.ndarray, edges: tuple[float, ...]) -> np.ndarray:
    return 1 + np.sum(modes[:, None] > np.asarray(edges)[None, :], axis=1)


def scores(cats: np.ndarray, ratings: np.ndarray) -> dict:
    return {"exact": float(np.mean(cats == ratings)), "within_one": float(np.mean(abs(cats - ratings) <= 1)),
            "mean_abs_diff": float(np.mean(abs(cats - ratings))), "bias": float(np.mean(cats - ratings))}


def choose(modes: np.ndarray, ratings: np.ndarray, grid: tuple[float, ...]) -> tuple[float, ...]:
    """The increasing edges closest to the ratings: exact agreement, then mean difference, then the lowest."""
    best = None
    for edges in itertools.combinations(grid, 3):
        s = scores(categories(modes, edges), ratings)
        key = (-s["exact"], s["mean_abs_diff"], edges)
        best = key if best is None or key < best else best
    return best[2]


def judge(task, ok: list[dict], trials: int, grid: tuple[float, ...]) -> dict:
    """Held-out-family and in-sample agreement of simulated tools (cache rows) with their ratings."""
    modes = np.array([r["mode"] for r in ok], float)
    ratings = np.array([r["rating"] for r in ok])
    families = np.array([r["family"] for r in ok])
    held_out = np.zeros(len(ok), int)
    chosen_for = {}
    for family in sorted(set(families)):
        inside = families == family
        edges = choose(modes[~inside], ratings[~inside], grid)
        chosen_for[family] = edges
        held_out[inside] = categories(modes[inside], edges)
    on_all = choose(modes, ratings, grid)
    rho = float(spearmanr(modes, ratings).statistic) if np.ptp(modes) > 0 else float("nan")
    majority = int(np.bincount(ratings).argmax())
    summary = {"task": task.name, "unit": task.unit, "sim_version": task.sim_version, "tools": len(ok),
               "trials": trials, "edge_grid": list(grid),
               "held_out_family": {**scores(held_out, ratings), "spearman": rho},
               "in_sample": {**scores(categories(modes, on_all), ratings), "spearman": rho},
               "majority_class": {"category": majority, "exact": float(np.mean(ratings == majority))},
               "chosen_on_all": list(on_all), "chosen_per_family": {f: list(e) for f, e in chosen_for.items()},
               "per_tool": [{"tool": r["tool"], "family": r["family"], "rating": r["rating"], "mode": r["mode"],
                             "held_out_category": int(c)} for r, c in zip(ok, held_out)],
               "date": time.strftime("%Y-%m-%d")}
    return summary


def markdown(summary: dict) -> str:
    """The calibration as a page: overall held out and in sample, then per family and per tool."""
    cv, ins, unit = summary["held_out_family"], summary["in_sample"], summary["unit"]
    lines = [f"# {summary['task']} calibration on ToolWeb: leave-one-family-out", "",
             f"Command: `{summary['command']}` ({summary['date']}, simulator version {summary['sim_version']})", "",
             f"{summary['tools']} rated ToolWeb tools, each held by its most plausible (grasp, action) pair, "
             f"{summary['trials']} trials each. Calibrated: the three category edges of the mode ({unit}), from "
             f"{', '.join(f'{e:g}' for e in summary['edge_grid'])}; for each family they are chosen on the "
             f"others. Chosen on all families: **{', '.join(f'{e:g}' for e in summary['chosen_on_all'])} {unit}**.",
             "", "| measure | held-out family | in sample |", "| --- | --- | --- |",
             f"| exact agreement with human ratings | **{cv['exact']:.0%}** | {ins['exact']:.0%} |",
             f"| within one category | {cv['within_one']:.0%} | {ins['within_one']:.0%} |",
             f"| mean absolute category difference | {cv['mean_abs_diff']:.2f} | {ins['mean_abs_diff']:.2f} |",
             f"| bias (category - rating) | {cv['bias']:+.2f} | {ins['bias']:+.2f} |",
             f"| Spearman, mode vs rating | **{cv['spearman']:.2f}** | {ins['spearman']:.2f} |",
             f"| majority class (category {summary['majority_class']['category']}) | "
             f"{summary['majority_class']['exact']:.0%} | |", "", "## Per family", "",
             f"| family | tools | edges chosen on the others ({unit}) | held-out exact | in-sample exact | "
             f"categories held out | human ratings | mode {unit} (min-max) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    on_all = summary["chosen_on_all"]
    for family, edges in summary["chosen_per_family"].items():
        rows = [r for r in summary["per_tool"] if r["family"] == family]
        ratings = np.array([r["rating"] for r in rows])
        held = np.array([r["held_out_category"] for r in rows])
        modes = np.array([r["mode"] for r in rows], float)
        lines.append(f"| {family} | {len(rows)} | {', '.join(f'{e:g}' for e in edges)} | "
                     f"{np.mean(held == ratings):.0%} | {np.mean(categories(modes, on_all) == ratings):.0%} | "
                     f"{''.join(map(str, held))} | {''.join(map(str, ratings))} | {modes.min():g}-{modes.max():g} |")
    lines += ["", "## Per tool (held out)", "", f"| tool | mode {unit} | category | rating |", "| --- | --- | --- | --- |"]
    lines += [f"| {r['tool']} | {r['mode']:g} | {r['held_out_category']} | {r['rating']} |" for r in summary["per_tool"]]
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
    args = parser.parse_args()
    task = get_task(args.task)
    cache = args.cache or args.out.with_suffix(".jsonl")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labelled, unmatched = read_labels(args.toolweb / task.ratings_csv, args.toolweb)
    labelled = labelled[: args.limit] if args.limit else labelled
    done = {}
    if cache.exists():
        for line in cache.read_text().splitlines():
            row = json.loads(line)
            if row.get("sim_version") == task.sim_version and len(row.get("outcomes", ())) == args.trials:
                done[row["file"]] = row
    jobs = [(task.name, t.path, t.mass_kg, t.rating, args.trials) for t in labelled
            if t.path.stem not in done and not args.judge_only]
    started = time.perf_counter()
    failed = []
    with multiprocessing.get_context("fork").Pool(args.workers) as pool, cache.open("a") as out:
        for row in pool.imap_unordered(simulate_tool, jobs, chunksize=1):
            if "error" in row:
                failed.append(row)
                continue
            done[row["file"]] = row
            out.write(json.dumps(row) + "\n")
            out.flush()
            print(f"{row['tool']}: mode {row['mode']:g} {task.unit}, rating {row['rating']} ({row['seconds']:.0f} s)",
                  flush=True)
    wall = time.perf_counter() - started
    wanted = {t.path.stem for t in labelled}
    ok = sorted((r for r in done.values() if r["file"] in wanted), key=lambda r: r["tool"].lower())
    summary = judge(task, ok, args.trials, EDGE_GRID[task.name])
    summary.update(failed=failed, unmatched_label_rows=unmatched, simulate_wall_s=wall,
                   command=f"PYTHONPATH=. python benchmarks/task_calibration.py --task {task.name} --out {args.out}")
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

"""Calibrate the hammering simulator's two free constants on ToolWeb, by leave-one-family-out cross-validation.

Every rated ToolWeb tool (labelled clouds as they are, unlabelled ones segmented
with ``auto``) is fitted, given its measured mass, held by its most plausible
(grasp, action) pair (``--pairs 1``, the default: a person's natural grip) or
judged by the deepest of its ``--pairs N`` most plausible pairs, and simulated
with ten trials at every point of a grid of the two calibrated constants: the
nail's friction (N) and one arm constant, the peak torque (N*m) or the top
speed (rad/s) of the elbow (``--torques`` / ``--speeds``: one of them a single
value). Everything else in the scene comes from the literature (``affordance_core/arm.py``, ``strike.SceneParams``).

Cross-validation over tool families (``evaluation.tool_family``: the mallet with
the hammers, skillets with pans, the knives together, ...): for each family the
grid point with the best exact agreement with the human ratings on all the
other families is chosen (ties: lower mean category difference, then higher
Spearman), and the held-out family is judged with it. The figures quoted are
those held-out ones; the in-sample figure (one grid point chosen on all
families, the constants the simulator ships with) is printed beside them.

    PYTHONPATH=. python benchmarks/calibration.py --out benchmarks/calibration.md
    PYTHONPATH=. python benchmarks/calibration.py --pairs 4 --out benchmarks/calibration_pairs4.md
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import copy  # noqa: E402
import dataclasses  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from affordance_core import hammering  # noqa: E402
from affordance_core.task import task_spec  # noqa: E402
from affordance_core.trials import binned_mode  # noqa: E402
from affordance_core.categories import depth_category  # noqa: E402
from affordance_core.evaluation import read_labels, tool_class, tool_family  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.scoring import trial_seed  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
FRICTIONS_N = (300.0, 450.0, 650.0, 900.0)
TORQUES_N_M = (hammering.SceneParams().arm.peak_torque_n_m,)  # the literature's, not calibrated
SPEEDS_RAD_S = (15.0, 20.0, 27.0, 36.0)
CONSTANT_NAMES = ("nail_friction_n", "peak_torque_n_m", "max_speed_rad_s")
LIGHT_CLASSES = ("spoon", "tablespoon", "tablefork")
HEAVY_CLASSES = ("hammer", "mallet")


def with_constants(scene: hammering.Scene, friction_n: float, torque_n_m: float, speed_rad_s: float) -> hammering.Scene:
    """The scene with another nail friction, peak torque and top speed (the compiled model's own copy)."""
    arm = dataclasses.replace(scene.params.arm, peak_torque_n_m=torque_n_m, max_speed_rad_s=speed_rad_s)
    params = dataclasses.replace(scene.params, nail_friction_n=friction_n, arm=arm)
    model = copy.copy(scene.model)
    model.dof_frictionloss[scene.nail_dof] = friction_n
    return dataclasses.replace(scene, model=model, params=params)


def simulate_tool(job: tuple) -> dict:
    """One tool: its mode depth (m) at every grid point, the deepest of its first ``n_pairs`` pairs."""
    path, mass_kg, rating, n_pairs, grid, n_trials = job
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cloud = load_tool(path)
            pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), max_pairs=n_pairs)
        except ValueError as err:
            return {"tool": path.stem, "error": str(err)}
    depths = np.zeros((len(grid), len(pairs.models)))
    for j, (pair, model) in enumerate(pairs.models.items()):
        scene = hammering.build_scene(model)
        seed = trial_seed(pairs.cloud.name, pair)
        for i, constants in enumerate(grid):
            s = with_constants(scene, *constants)
            trials = [hammering.run_trial(s, hammering.trial_setup(seed, k, s.params)) for k in range(n_trials)]
            depths[i, j] = binned_mode([t.depth_m for t in trials], task_spec("hammering").bin_width, n_trials)
    best = depths.argmax(axis=1)  # the first proposed among equals
    return {"tool": pairs.cloud.name, "class": tool_class(path.name), "family": tool_family(path.name),
            "mass_kg": mass_kg, "rating": rating, "segmented": pairs.segmented,
            "pairs": [list(p) for p in pairs.models], "mode_m": depths.max(axis=1).tolist(),
            "pair_index": best.tolist(), "seconds": time.perf_counter() - started}


def scores(depths_m: np.ndarray, ratings: np.ndarray) -> dict:
    categories = np.array([depth_category(d) for d in depths_m])
    rho = spearmanr(depths_m, ratings).statistic if len(ratings) > 2 and np.ptp(depths_m) > 0 else float("nan")
    return {"exact": float(np.mean(categories == ratings)),
            "within_one": float(np.mean(abs(categories - ratings) <= 1)),
            "mean_abs_diff": float(np.mean(abs(categories - ratings))), "spearman": float(rho),
            "bias": float(np.mean(categories - ratings))}


def choose(depths: np.ndarray, ratings: np.ndarray) -> int:
    """The grid point (row of ``depths``, tools in columns) closest to the ratings: exact, then mean diff, then rho."""
    keyed = []
    for i, row in enumerate(depths):
        s = scores(row, ratings)
        keyed.append((-s["exact"], s["mean_abs_diff"], -np.nan_to_num(s["spearman"], nan=-1.0), i))
    return min(keyed)[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/calibration.md"))
    parser.add_argument("--pairs", type=int, default=1, help="deepest of the N most plausible pairs (1: natural grip)")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--frictions", default=",".join(f"{v:g}" for v in FRICTIONS_N), help="N, comma-separated")
    parser.add_argument("--torques", default=",".join(f"{v:g}" for v in TORQUES_N_M), help="N*m, comma-separated")
    parser.add_argument("--speeds", default=",".join(f"{v:g}" for v in SPEEDS_RAD_S), help="rad/s, comma-separated")
    parser.add_argument("--limit", type=int, default=None, help="only the first N tools (for a quick look)")
    args = parser.parse_args()
    try:
        frictions = [float(v) for v in args.frictions.split(",")]
        torques = [float(v) for v in args.torques.split(",")]
        speeds = [float(v) for v in args.speeds.split(",")]
    except ValueError:
        parser.error("--frictions, --torques and --speeds are comma-separated numbers")
    if len(torques) > 1 and len(speeds) > 1:
        parser.error("calibrate at most two constants: the friction and one of --torques or --speeds")
    if args.pairs < 1:
        parser.error("--pairs is at least 1")
    grid = list(itertools.product(frictions, torques, speeds))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labelled, unmatched = read_labels(args.toolweb / "groundtruth_hammering_nail.csv", args.toolweb)
    labelled = labelled[: args.limit] if args.limit else labelled
    jobs = [(t.path, t.mass_kg, t.rating, args.pairs, grid, args.trials) for t in labelled]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        rows = pool.map(simulate_tool, jobs, chunksize=1)
    wall = time.perf_counter() - started
    ok = sorted((r for r in rows if "error" not in r), key=lambda r: r["tool"].lower())
    failed = [r for r in rows if "error" in r]

    depths = np.array([r["mode_m"] for r in ok]).T  # grid x tools
    ratings = np.array([r["rating"] for r in ok])
    families = np.array([r["family"] for r in ok])
    in_sample = choose(depths, ratings)
    held_out = np.zeros(len(ok))
    chosen_for = {}
    for family in sorted(set(families)):
        inside = families == family
        i = choose(depths[:, ~inside], ratings[~inside])
        chosen_for[family] = grid[i]
        held_out[inside] = depths[i, inside]
    cv, fit = scores(held_out, ratings), scores(depths[in_sample], ratings)
    heavy = [d for d, r in zip(held_out, ok) if r["class"] in HEAVY_CLASSES]
    light = [d for d, r in zip(held_out, ok) if r["class"] in LIGHT_CLASSES]
    ratio = statistics.median(heavy) / max(statistics.median(light), 1e-4) if heavy and light else float("nan")
    friction, torque, speed = grid[in_sample]
    summary = {"tools": len(ok), "failed": failed, "unmatched_label_rows": unmatched, "pairs": args.pairs,
               "grid": {"nail_friction_n": frictions, "peak_torque_n_m": torques, "max_speed_rad_s": speeds},
               "held_out_family": cv, "in_sample": fit,
               "chosen_on_all": dict(zip(CONSTANT_NAMES, grid[in_sample])),
               "chosen_per_family": {f: dict(zip(CONSTANT_NAMES, c)) for f, c in chosen_for.items()},
               "median_depth_heavy_over_light": ratio, "sim_version": hammering.SIM_VERSION, "wall_s": wall}

    grip = "its most plausible (grasp, action) pair (natural grip)" if args.pairs == 1 else \
        f"the deepest of its {args.pairs} most plausible (grasp, action) pairs"
    varied = [(name, values) for name, values in (("nail friction", frictions), ("peak elbow torque", torques),
                                                  ("top elbow speed", speeds)) if len(values) > 1]
    fixed = [f"{name} {values[0]:g}" for name, values in (("peak elbow torque (N*m)", torques),
                                                           ("top elbow speed (rad/s)", speeds)) if len(values) == 1]
    command = (f"PYTHONPATH=. python benchmarks/calibration.py --frictions {args.frictions} --torques {args.torques} "
               f"--speeds {args.speeds}" + (f" --pairs {args.pairs}" if args.pairs != 1 else "") + f" --out {args.out}")
    lines = [
        "# Simulator calibration on ToolWeb: leave-one-family-out",
        "",
        f"Command: `{command}` ({time.strftime('%Y-%m-%d')}, {wall:.0f} s on {args.workers} processes)",
        "",
        f"{len(ok)} rated ToolWeb tools ({sum(r['segmented'] for r in ok)} segmented automatically), each held by "
        f"{grip}, {args.trials} trials per grid point; simulator version {hammering.SIM_VERSION}. Calibrated: "
        + "; ".join(f"{name} over {', '.join(f'{v:g}' for v in values)}" for name, values in varied)
        + f" ({', '.join(fixed)}, every other constant from the literature). For each family the grid point is "
        f"chosen on the other families; chosen on all families: **{friction:g} N, {torque:g} N*m, {speed:g} rad/s**.",
        "",
        "| measure | held-out family | in sample |",
        "| --- | --- | --- |",
        f"| exact agreement with human ratings | **{cv['exact']:.0%}** | {fit['exact']:.0%} |",
        f"| within one category | {cv['within_one']:.0%} | {fit['within_one']:.0%} |",
        f"| mean absolute category difference | {cv['mean_abs_diff']:.2f} | {fit['mean_abs_diff']:.2f} |",
        f"| bias (category - rating) | {cv['bias']:+.2f} | {fit['bias']:+.2f} |",
        f"| Spearman, mode depth vs rating | **{cv['spearman']:.2f}** | {fit['spearman']:.2f} |",
        f"| median depth, hammers and mallet / spoons, tablespoons, forks | {ratio:.1f} | |",
        "",
        "## Per family",
        "",
        "| family | tools | constants chosen on the others (N, N*m, rad/s) | held-out exact | in-sample exact | "
        "categories held out | human ratings | mode depth mm held out (min-max) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for family in sorted(set(families)):
        inside = families == family
        f_cv, f_fit = scores(held_out[inside], ratings[inside]), scores(depths[in_sample, inside], ratings[inside])
        cats = "".join(str(depth_category(d)) for d in held_out[inside])
        mm = held_out[inside] * 1000
        lines.append(f"| {family} | {inside.sum()} | {', '.join(f'{v:g}' for v in chosen_for[family])} | "
                     f"{f_cv['exact']:.0%} | {f_fit['exact']:.0%} | {cats} | {''.join(map(str, ratings[inside]))} | "
                     f"{mm.min():.0f}-{mm.max():.0f} |")
    lines += ["", "## Per tool (held out)", "", "| tool | mass kg | grasp -> action | mode mm | category | rating |",
              "| --- | --- | --- | --- | --- | --- |"]
    for r, d in zip(ok, held_out):
        pair = r["pairs"][r["pair_index"][grid.index(chosen_for[r["family"]])]]
        segmented = " (segmented)" if r["segmented"] else ""
        lines.append(f"| {r['tool']} | {r['mass_kg']:.3f} | {pair[0]} -> {pair[1]}{segmented} | "
                     f"{d * 1000:.0f} | {depth_category(d)} | {r['rating']} |")
    for r in failed:
        lines.append(f"| {r['tool']} | | | failed: {r['error']} | | |")
    if unmatched:
        lines += ["", f"Rows of the ratings CSV naming no file (left out): {', '.join(unmatched)}."]
    with atomic_path(args.out) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    with atomic_path(args.out.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps({"summary": summary, "tools": ok}, indent=1))
    print("\n".join(lines[:16]))


if __name__ == "__main__":
    main()

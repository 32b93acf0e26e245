"""Calibrate the hammering simulator against the ToolWeb tools and their human ratings.

Every labelled ToolWeb cloud is fitted part by part (its own ``segm`` labels),
given its mass from ``groundtruth_hammering_nail.csv``, and simulated with
every ordered (grasp, action) pair of its largest parts; the best pair's mode
depth and category are compared with the human rating. Writes a markdown
report (per tool, per class next to the Gazebo ranges of DESIGN.md, overall
exact agreement and Spearman correlation) and the same numbers as JSON.

    PYTHONPATH=. python benchmarks/calibration.py --out benchmarks/calibration.md

``--nail-friction`` and ``--torque`` override the scene's given constants, to
explore what the ratings and class ranges ask of the physics (never per tool).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import re  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from affordance_core import sim  # noqa: E402
from affordance_core.errors import ToolInputError  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.model import build_tool_model, fit_parts  # noqa: E402
from affordance_core.parts import MAX_PAIRED_PARTS, candidate_pairs, pairable  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
MAX_PARTS = MAX_PAIRED_PARTS

# DESIGN.md: best mean depth per tool in the same group's Gazebo runs, mm.
GAZEBO_RANGES_MM = {
    "hammer": "8-22", "mallet": "11", "fryingpan": "9-19", "skillet": "9-19", "kitchenknife": "3-7",
    "mug": "3-8", "rollingpin": "4-9", "spoon": "< 1", "tablespoon": "< 1", "tablefork": "< 1",
    "pencil": "< 1", "pen": "< 1",
}
CLASS_NAMES = {"fyingpan": "fryingpan"}  # the dataset's own spelling


def tool_class(name: str) -> str:
    stem = re.sub(r"_\d+_3dwh$", "", name.lower())
    return CLASS_NAMES.get(stem, stem)


def read_ratings(toolweb: Path) -> dict[str, tuple[float, int]]:
    """File stem (lower case) -> (mass kg, rating 1-4), from the CSV as it is (no header)."""
    ratings = {}
    for line in (toolweb / "groundtruth_hammering_nail.csv").read_text().splitlines():
        fields = line.strip().split(",")
        if len(fields) >= 3 and fields[0]:
            ratings[fields[0].lower().removesuffix(".ply")] = (float(fields[1]), int(fields[2]))
    return ratings


def simulate_tool(job: tuple[Path, float, sim.SceneParams, int]) -> dict:
    path, mass_kg, params, n_trials = job
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cloud = load_tool(path)
    single = len(cloud.part_labels) < 2
    try:
        cloud = pairable(cloud)
        parts, fits = fit_parts(cloud)
    except ToolInputError as err:
        return {"tool": cloud.name, "error": str(err)}
    pairs = {}
    for grasp, action in candidate_pairs({label: fit.n_points for label, fit in fits.items()}, MAX_PARTS):
        model = build_tool_model(cloud, parts, grasp, action, mass_kg=mass_kg)
        result = sim.simulate_trials(model, n_trials=n_trials, seed=f"{cloud.name}:{grasp}:{action}:{sim.SIM_VERSION}",
                                     params=params)
        pairs[(grasp, action)] = result
    best = max(pairs, key=lambda k: (pairs[k].mode_m, float(np.mean(pairs[k].depths_m))))
    result = pairs[best]
    return {
        "tool": cloud.name, "class": tool_class(cloud.name), "mass_kg": mass_kg,
        "grasp_part": best[0], "action_part": best[1],
        "mode_mm": result.mode_m * 1000, "mean_mm": float(np.mean(result.depths_m)) * 1000,
        "category": result.category, "statuses": list(result.statuses),
        "poor_fits": [label for label, fit in fits.items() if fit.poor], "split": single,
        "seconds": time.perf_counter() - started,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/calibration.md"))
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--nail-friction", type=float, default=None, help="N (default: the scene's)")
    parser.add_argument("--torque", type=float, default=None, help="N*m (default: the scene's)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N tools (for a quick look)")
    args = parser.parse_args()

    params = sim.SceneParams()
    if args.nail_friction is not None:
        params = dataclasses.replace(params, nail_friction_n=args.nail_friction)
    if args.torque is not None:
        params = dataclasses.replace(params, torque_n_m=args.torque)
    ratings = read_ratings(args.toolweb)
    files, unrated = [], []
    for path in sorted(args.toolweb.glob("*_3dwh.ply")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            labelled = load_tool(path).labels is not None
        if labelled:
            (files if path.stem.lower() in ratings else unrated).append(path)
    files = files[: args.limit] if args.limit else files
    jobs = [(path, ratings[path.stem.lower()][0], params, args.trials) for path in files]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        rows = pool.map(simulate_tool, jobs, chunksize=1)
    wall = time.perf_counter() - started

    ok = [r for r in rows if "error" not in r]
    for r in ok:
        r["rating"] = ratings[r["tool"].lower()][1]
    categories = np.array([r["category"] for r in ok])
    human = np.array([r["rating"] for r in ok])
    depths = np.array([r["mode_mm"] for r in ok])
    exact = float(np.mean(categories == human))
    within_one = float(np.mean(np.abs(categories - human) <= 1))
    mean_abs = float(np.mean(np.abs(categories - human)))
    rho = float(spearmanr(depths, human).statistic) if len(ok) > 2 else float("nan")
    majority = int(np.bincount(human).argmax())
    summary = {
        "tools": len(ok), "failed": [r for r in rows if "error" in r], "unrated": [p.stem for p in unrated],
        "exact_agreement": exact,
        "within_one": within_one, "mean_abs_category_difference": mean_abs, "spearman_depth_rating": rho,
        "majority_class_exact": float(np.mean(human == majority)),
        "params": {"nail_friction_n": params.nail_friction_n, "torque_n_m": params.torque_n_m,
                   "sim_version": sim.SIM_VERSION},
        "wall_s": wall,
    }

    classes = sorted({r["class"] for r in ok})
    lines = [
        "# Simulator calibration on ToolWeb",
        "",
        f"Command: `PYTHONPATH=. python benchmarks/calibration.py"
        + (f" --nail-friction {args.nail_friction:g}" if args.nail_friction is not None else "")
        + (f" --torque {args.torque:g}" if args.torque is not None else "") + "`",
        "",
        f"{len(ok)} labelled tools, {args.trials} trials each, best of the ordered pairs of their {MAX_PARTS} "
        f"largest parts (a one-part tool is cut in two halves across its long axis); nail friction {params.nail_friction_n:g} N, torque {params.torque_n_m:g} N*m, "
        f"simulator version {sim.SIM_VERSION}; {wall:.0f} s on {args.workers} processes.",
        "",
        "| measure | value |",
        "| --- | --- |",
        f"| exact agreement with human ratings | {exact:.0%} |",
        f"| within one category | {within_one:.0%} |",
        f"| mean absolute category difference | {mean_abs:.2f} |",
        f"| Spearman, mode depth vs rating | {rho:.2f} |",
        f"| majority class ({majority}) exact agreement | {summary['majority_class_exact']:.0%} |",
        "",
        "## Per class",
        "",
        "| class | tools | mode depth mm (min-max) | categories | human ratings | Gazebo best mean mm |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name in classes:
        members = [r for r in ok if r["class"] == name]
        d = [r["mode_mm"] for r in members]
        cats = "".join(str(r["category"]) for r in members)
        rates = "".join(str(r["rating"]) for r in members)
        lines.append(f"| {name} | {len(members)} | {min(d):.0f}-{max(d):.0f} | {cats} | {rates} | "
                     f"{GAZEBO_RANGES_MM.get(name, '')} |")
    lines += ["", "## Per tool", "",
              "| tool | mass kg | grasp -> action | mode mm | mean mm | category | rating | poor fits |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in ok:
        pair = f"{r['grasp_part']} -> {r['action_part']}" + (" (halves)" if r["split"] else "")
        lines.append(f"| {r['tool']} | {r['mass_kg']:.3f} | {pair} | "
                     f"{r['mode_mm']:.0f} | {r['mean_mm']:.1f} | {r['category']} | {r['rating']} | "
                     f"{', '.join(map(str, r['poor_fits'])) or '-'} |")
    for r in summary["failed"]:
        lines.append(f"| {r['tool']} | | | | | failed: {r['error']} | | |")
    if unrated:
        lines += ["", f"Labelled but absent from the ratings CSV (names there differ), so not simulated: "
                      f"{', '.join(p.stem for p in unrated)}."]
    with atomic_path(args.out) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    with atomic_path(args.out.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps({"summary": summary, "tools": ok}, indent=1))
    print("\n".join(lines[:16]))


if __name__ == "__main__":
    main()

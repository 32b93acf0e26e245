"""How scooping's counts depend on its world: the box's width, grain size, grain friction and the wrist.

A panel of rated ToolWeb tools, the first two of each family (by name) in the
scooping ratings, each given its measured mass and held by its most plausible
(grasp, action) pair, is scooped three times in each world below; a world is
``scooping.SceneParams`` with a few fields changed, the shipped one first.
Reported per world: each tool's grains held (median of the trials) and the
volume of those grains (cm^3, so that worlds of different grains compare),
Spearman of the volume against people's ratings on the panel, and the
median seconds a trial takes on one core. Nothing is calibrated here and no
edge is chosen: it says which way each change moves the tools, not a
category agreement.

    PYTHONPATH=. python benchmarks/scooping_world.py --out benchmarks/scooping_world.json
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from affordance_core import scooping  # noqa: E402
from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.evaluation import read_labels, tool_family  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.scoop import grain_volume_m3  # noqa: E402
from affordance_core.scoring import trial_seed  # noqa: E402
from affordance_core.task import get_task  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from task_calibration import panel_tools  # noqa: E402  (benchmarks/task_calibration.py)

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
WORLD = scooping.SceneParams()
SMALL_RADIUS_M = 0.007
SMALL = dict(grain_radius_m=SMALL_RADIUS_M, max_grains=1500, layers=3,
             grain_mass_kg=WORLD.grain_mass_kg * (SMALL_RADIUS_M / WORLD.grain_radius_m) ** 3,
             box_width_grains=round(WORLD.box_width_grains * WORLD.grain_radius_m / SMALL_RADIUS_M))
"""Grains of 7 mm (a chickpea's size) of the world's density, the bed three of them deep (42 mm: ten would
match the world's 145 mm and cost many times a trial), up to 1500 of them, in a box of the shipped width in
metres (``box_width_grains`` counts grains)."""
WORLDS = {
    "shipped (version 7, a box 7 grains wide, 5 deep)": {},
    "no levelling in the grains (version 5's swing)": {"level_in_grains": False},
    "a box 5 grains wide": {"box_width_grains": 5},
    "a box as wide as the tool (version 3)": {"box_width_grains": None},
    "version 5's swing, the wrist levelling on the way up": {"level_in_grains": False, "wrist_scoop": True},
    "grain friction 0.4": {"grain_friction": 0.4},
    "grains 7 mm": SMALL,
    "a box 3 grains deep (version 6's)": {"layers": 3, "max_grains": 300},
}
"""Each world's changes to the shipped ``SceneParams`` (version 7: the wrist levels the tool in the grains, since
version 6, in a box the group's 5 grains deep). Version 5 lifted the tool with the forearm alone, the group's
swing; its wrist option turned the tool level at the forearm's speed from the bottom of the swing
(``wrist_scoop``). Friction 0.4: about dry rice or wheat on steel, against the group's 0.1. The box's width is the
world's (5 x 7 grains, 7 across the swing); here it shows what each width does to each tool. Version 6's box was
3 grains deep (87 mm, about a mug's height, up to 300 grains), and its mugs came out nearly empty."""
TRIALS = 3


def panel(toolweb: Path, per_family: int) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labelled, _ = read_labels(toolweb / get_task("scooping_grains").ratings_csv, toolweb)
    return panel_tools(labelled, per_family)


def scoop(job: tuple) -> dict:
    """One tool in one world: grains held per trial and seconds per trial."""
    world, path, mass_kg, rating = job
    task = get_task("scooping_grains")
    params = replace(WORLD, **WORLDS[world])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cloud = load_tool(path)
        pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), max_pairs=1, task=task.name)
    (pair, model), = pairs.models.items()
    scene = scooping.build_scene(model, params)
    started = time.perf_counter()
    result = task.simulate(model, TRIALS, seed=trial_seed(pairs.cloud.name, pair, task), scene=scene)
    seconds = (time.perf_counter() - started) / TRIALS
    grain_cm3 = grain_volume_m3(params.grain_radius_m) * 1e6
    held = float(np.median(result.outcomes))
    return {"world": world, "tool": pairs.cloud.name, "family": tool_family(path.name), "rating": rating,
            "grains": list(result.outcomes), "statuses": list(result.statuses), "median_grains": held,
            "median_cm3": held * grain_cm3, "box_grains": len(scene.grain_bodies), "seconds_per_trial": seconds}


def summarise(rows: list[dict], worlds: list[str]) -> dict:
    out = {}
    for world in worlds:
        mine = sorted((r for r in rows if r["world"] == world), key=lambda r: r["tool"].lower())
        volume = np.array([r["median_cm3"] for r in mine])
        ratings = np.array([r["rating"] for r in mine])
        families = sorted({r["family"] for r in mine})
        out[world] = {
            "spearman_volume_rating": float(spearmanr(volume, ratings).statistic) if np.ptp(volume) > 0 else None,
            "tools_holding_any": int(np.sum(volume > 0)),
            "median_seconds_per_trial": float(np.median([r["seconds_per_trial"] for r in mine])),
            "unstable_trials": sum(s != "ok" for r in mine for s in r["statuses"]),
            "median_cm3_by_family": {f: float(np.median([r["median_cm3"] for r in mine if r["family"] == f]))
                                     for f in families},
            "rating_by_family": {f: float(np.median([r["rating"] for r in mine if r["family"] == f]))
                                 for f in families}}
    return out


def markdown(result: dict) -> str:
    worlds = list(result["worlds"])
    lines = ["# Scooping: how the counts depend on the world", "",
             f"Command: `{result['command']}` ({result['date']}, {result['tools']} tools, {TRIALS} trials each "
             f"per world, {result['wall_s'] / 60:.0f} min on {result['workers']} processes)", "",
             "| world | Spearman, volume held vs rating | tools holding any | s per trial (median, one core) "
             "| unstable trials |", "| --- | --- | --- | --- | --- |"]
    for w in worlds:
        s = result["worlds"][w]
        rho = "n/a" if s["spearman_volume_rating"] is None else f"{s['spearman_volume_rating']:.2f}"
        lines.append(f"| {w} | {rho} | {s['tools_holding_any']} | {s['median_seconds_per_trial']:.1f} "
                     f"| {s['unstable_trials']} |")
    lines += ["", "## Volume held per family (median over the panel's tools, cm^3)", "",
              "| family | rating (median) | " + " | ".join(worlds) + " |", "|" + " --- |" * (len(worlds) + 2)]
    first = result["worlds"][worlds[0]]
    for f in first["median_cm3_by_family"]:
        lines.append(f"| {f} | {first['rating_by_family'][f]:g} | " + " | ".join(
            f"{result['worlds'][w]['median_cm3_by_family'][f]:.0f}" for w in worlds) + " |")
    lines += ["", "## Per tool (grains held in each trial)", "", "| tool | rating | " + " | ".join(worlds) + " |",
              "|" + " --- |" * (len(worlds) + 2)]
    by = {(r["tool"], r["world"]): r for r in result["rows"]}
    for tool in sorted({r["tool"] for r in result["rows"]}, key=str.lower):
        rating = by[(tool, worlds[0])]["rating"]
        lines.append(f"| {tool} | {rating} | " + " | ".join(
            " ".join(f"{g:g}" for g in by[(tool, w)]["grains"]) for w in worlds) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--per-family", type=int, default=2)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--worlds", default=",".join(str(k) for k in range(len(WORLDS))),
                        help="comma-separated indices into WORLDS (default: all; the shipped one is 0)")
    args = parser.parse_args()
    worlds = [list(WORLDS)[int(k)] for k in args.worlds.split(",")]
    tools = panel(args.toolweb, args.per_family)
    # The slowest jobs (small grains fill big boxes, last in WORLDS) first, so the pool ends together.
    jobs = [(w, t.path, t.mass_kg, t.rating) for w in sorted(worlds, key=list(WORLDS).index, reverse=True)
            for t in tools]
    started = time.perf_counter()
    rows = []
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        for row in pool.imap_unordered(scoop, jobs, chunksize=1):
            rows.append(row)
            print(f"{row['world']}: {row['tool']} {row['grains']} ({row['seconds_per_trial']:.1f} s/trial)", flush=True)
    chosen = "" if len(worlds) == len(WORLDS) else f" --worlds {args.worlds}"
    result = {"command": f"PYTHONPATH=. python benchmarks/scooping_world.py --out {args.out}{chosen}",
              "date": time.strftime("%Y-%m-%d"), "tools": len(tools), "trials": TRIALS, "workers": args.workers,
              "wall_s": time.perf_counter() - started, "worlds": summarise(rows, worlds),
              "changes": {w: WORLDS[w] for w in worlds},
              "rows": sorted(rows, key=lambda r: (r["tool"].lower(), r["world"]))}
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(result, indent=1) + "\n")
    with atomic_path(args.out.with_suffix(".md")) as tmp:
        tmp.write_text(markdown(result))
    for w, s in result["worlds"].items():
        print(f"{w}: Spearman {s['spearman_volume_rating']}, {s['tools_holding_any']} tools hold any, "
              f"{s['median_seconds_per_trial']:.1f} s/trial")


if __name__ == "__main__":
    main()

"""Benchmark the ideal blow (``strike.ideal_blow``) against the hammering simulator and against people.

Every rated ToolWeb tool with a measured mass (``groundtruth_hammering_nail.csv``),
its own part labels, held by its natural pair (``assembly.tool_pairs``), is
simulated (10 trials, ``scoring.simulate_pairs``) and worked out by hand. No
constant is fitted here: the ideal blow reads the simulator's world
(``strike.SceneParams``, its two calibrated constants included). Reported: how
often the ideal depth's category is the simulator's and the people's, the
Spearman correlations, the elbow's speed at contact against the trials'
median, the CPU time of one ideal blow, and the tools where the two disagree
with their trials' outcomes (a miss or a glance is what the ideal blow leaves
out). The ideal depth is graded as the simulator grades its blows: stopped
by the box, rounded to whole millimetres; beside it, the same stopped where
another part of the tool meets the box (``strike.box_clearance_m``).

    PYTHONPATH=. python benchmarks/ideal_blow.py --workers 2 --out benchmarks/ideal_blow.json
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.categories import depth_category  # noqa: E402
from affordance_core.evaluation import LabelledTool, read_labels, tool_class  # noqa: E402
from affordance_core.io import load_tool  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.scoring import simulate_pairs  # noqa: E402
from affordance_core.strike import (SceneParams, box_clearance_m, ideal_blow, nail_depth_m,  # noqa: E402
                                    nail_mass_kg, nail_travel_m, scored_depth_m)

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
LIGHT_KG = 0.03
"""Tools lighter than this at their striking point are where the nail's 4.8 g could matter."""


def inelastic_depth_m(effective_mass_kg: float, strike_speed_m_s: float, params: SceneParams = SceneParams()) -> float:
    """The ideal depth had the nail's mass taken its share of the blow as a free body (an inelastic hit), m: the
    alternative ``strike.ideal_blow`` leaves out, measured here."""
    mass_kg = effective_mass_kg + nail_mass_kg(params)
    return nail_depth_m(mass_kg, effective_mass_kg * strike_speed_m_s / mass_kg, params)


def scored_category(depth_m: float, stop_m: float | None = None) -> int:
    """A depth's category as the simulator scores a blow (``strike.scored_depth_m``), stopped at ``stop_m``."""
    return depth_category(scored_depth_m(depth_m, stop_m=stop_m))


def judge(tool: LabelledTool) -> dict:
    """One tool's simulated and ideal blows at its natural pair."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # re-estimated normals: not what is measured here
        cloud = load_tool(tool.path)
        pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=tool.mass_kg), max_pairs=1)
    pair, model = next(iter(pairs.models.items()))
    start = time.process_time()
    blow = ideal_blow(model)
    ideal_s = time.process_time() - start
    result = simulate_pairs(pairs)[pair]
    speeds = [t.contact_speed_rad_s for t in result.trials if np.isfinite(t.contact_speed_rad_s)]
    return {"tool": tool.path.name.removesuffix("_3dwh.ply"), "class": tool_class(tool.path.name),
            "rating": tool.rating, "mass_kg": tool.mass_kg, "pair": list(pair),
            "sim_depth_m": result.score, "sim_category": result.category, "outcomes_m": list(result.outcomes),
            "statuses": list(result.statuses), "sim_speed_rad_s": float(np.median(speeds)) if speeds else None,
            "ideal_depth_m": blow.depth_m, "ideal_category": scored_category(blow.depth_m),
            "ideal_speed_rad_s": blow.elbow_speed_rad_s, "effective_mass_kg": blow.effective_mass_kg,
            "energy_j": blow.energy_j, "inelastic_depth_m": inelastic_depth_m(blow.effective_mass_kg,
                                                                               blow.strike_speed_m_s),
            "ideal_cpu_s": ideal_s, "clearance_m": box_clearance_m(model)}


def table(rows: list[dict]) -> str:
    ideal = np.array([r["ideal_category"] for r in rows])
    sim = np.array([r["sim_category"] for r in rows])
    rating = np.array([r["rating"] for r in rows])
    ideal_d = np.array([r["ideal_depth_m"] for r in rows])
    stop_m = nail_travel_m()
    inelastic_d = np.array([r["inelastic_depth_m"] for r in rows])
    inelastic = np.array([scored_category(d) for d in inelastic_d])
    raw = np.array([depth_category(d) for d in ideal_d])
    light = np.array([r["effective_mass_kg"] < LIGHT_KG for r in rows])
    sim_d = np.array([r["sim_depth_m"] for r in rows])
    square = np.array([all(s == "ok" for s in r["statuses"]) and max(r["outcomes_m"]) - min(r["outcomes_m"]) <= 0.003
                       for r in rows])
    speed = [abs(r["ideal_speed_rad_s"] / r["sim_speed_rad_s"] - 1) for r in rows if r["sim_speed_rad_s"]]
    clearance = np.array([r["clearance_m"] for r in rows])
    stopped = np.array([scored_category(d, c) for d, c in zip(ideal_d, clearance)])
    lines = ["| judge | tools | category = simulator's | within one | Spearman depth~simulator | exact vs people "
             "| Spearman depth~rating |", "|---|---:|---:|---:|---:|---:|---:|",
             f"| ideal blow | {len(rows)} | {np.mean(ideal == sim):.0%} | {np.mean(abs(ideal - sim) <= 1):.0%} "
             f"| {spearmanr(ideal_d, sim_d)[0]:.2f} | {np.mean(ideal == rating):.0%} "
             f"| {spearmanr(ideal_d, rating)[0]:.2f} |",
             f"| simulator | {len(rows)} | | | | {np.mean(sim == rating):.0%} | {spearmanr(sim_d, rating)[0]:.2f} |",
             "",
             f"Graded as it is, unbinned: the ideal category is the simulator's on {np.mean(raw == sim):.0%}.",
             f"Tools whose ten blows all landed within 3 mm of each other: {square.sum()}; there the ideal category is "
             f"the simulator's on {np.mean(ideal[square] == sim[square]):.0%} and the ideal depth is a median "
             f"{np.median(np.minimum(ideal_d, stop_m)[square] / np.maximum(sim_d[square], 1e-4)):.2f} times the "
             f"simulated mode (the box stops the nail at {1000 * stop_m:.0f} mm; deeper ideal blows count as that).",
             f"Elbow speed at contact, ideal against the trials' median: median |difference| "
             f"{100 * np.median(speed):.1f}% (max {100 * max(speed):.1f}%).",
             f"With the nail's {1000 * nail_mass_kg():.1f} g taken in as an inelastic hit: the category is the "
             f"simulator's on {np.mean(inelastic == sim):.0%}; on the {light.sum()} tools lighter than "
             f"{1000 * LIGHT_KG:.0f} g at their striking point, the ideal depth is a median "
             f"{np.median(ideal_d[light] / np.maximum(sim_d[light], 1e-4)):.2f} of the simulated mode without it "
             f"and {np.median(inelastic_d[light] / np.maximum(sim_d[light], 1e-4)):.2f} with it.",
             f"Stopped where a part of the tool meets the box or the table (`strike.box_clearance_m`; a miss "
             f"where one already reaches into them): the category is the simulator's on {np.mean(stopped == sim):.0%}"
             f"; {np.sum(clearance < nail_travel_m() - 1e-9)} tools have a part that stops the nail short of the box.",
             f"CPU per ideal blow: median {1000 * statistics.median(r['ideal_cpu_s'] for r in rows):.1f} ms.",
             "", "Where the categories differ (simulated mode, ideal depth, each trial's depth, mm):", ""]
    for r in rows:
        if r["ideal_category"] != r["sim_category"]:
            trials = " ".join("miss" if status != "ok" else f"{1000 * depth:.0f}"
                              for depth, status in zip(r["outcomes_m"], r["statuses"]))
            lines.append(f"- {r['tool']}: simulator {r['sim_category']} ({1000 * r['sim_depth_m']:.0f}), ideal "
                         f"{r['ideal_category']} ({1000 * r['ideal_depth_m']:.1f}); trials {trials}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=TOOLWEB, help="ToolWeb folder (default: ../shared's)")
    parser.add_argument("--workers", type=int, default=1, help="processes")
    parser.add_argument("--only", default="", help="comma-separated tool-name prefixes")
    parser.add_argument("--out", type=Path, help="write the rows and the table as JSON")
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the CSV's misnamed rows: left out, as the evaluation does
        tools, _ = read_labels(args.data / "groundtruth_hammering_nail.csv", args.data)
    prefixes = [p for p in args.only.split(",") if p]
    tools = sorted((t for t in tools if not prefixes or t.path.name.startswith(tuple(prefixes))),
                   key=lambda t: t.path.name)
    started = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = []
        for row in pool.map(judge, tools):
            rows.append(row)
            print(f"{row['tool']:22s} simulator {1000 * row['sim_depth_m']:5.1f} mm  ideal "
                  f"{1000 * row['ideal_depth_m']:5.1f} mm", flush=True)
    text = table(rows)
    print(text)
    print(f"{len(rows)} tools in {time.perf_counter() - started:.0f} s wall")
    if args.out:
        args.out.write_text(json.dumps({"rows": rows, "table": text}, indent=1) + "\n")


if __name__ == "__main__":
    main()

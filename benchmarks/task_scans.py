"""Lifting and scooping on scan-like copies of ToolWeb: does a task's simulator judge a scan as it judges the cloud?

Every ToolWeb tool rated for the task is scanned under each preset of
``benchmarks/scans.py`` asked for (seeded by the tool's name, as there; for
``clean`` it is the cloud itself, which tells what segmenting anew changes
from what the scanner does), its labels dropped, and goes through what
``affordance simulate FILE --task TASK --mass M`` does: segmented anew
(``auto``), fitted, held by its most
plausible (grasp, action) pair, given ToolWeb's measured mass and simulated
(as many trials as the calibration's). Each tool is judged as the
calibration judged its clean cloud with its family held out
(``benchmarks/task_calibration.py``'s JSON, ``--calibration``): the world or
outcome and the category edges chosen on the other families; with
``--shipped``, as ``affordance simulate`` judges it, in the world and by the
edges chosen on all families, against the clean cloud's in-sample category.
A calibration of a candidate world (``task_calibration.py --scene``) judges
the copies in that world (not with ``--shipped``: it is not the world
shipped). Nothing is chosen here. The table gives, per preset, agreement with people
and with the clean cloud's own category (the calibration's), and per family
where they part.

    PYTHONPATH=. python benchmarks/task_scans.py --task lifting_pancake \\
        --calibration benchmarks/runs/2026-12-24/lifting_calibration.json --out /tmp/lifting_scans.json
    PYTHONPATH=. python benchmarks/task_scans.py --task scooping_grains --presets clean,sl_2v_mesh \\
        --calibration benchmarks/runs/2026-12-24/scooping_calibration.json --out /tmp/scooping_scans.json
    PYTHONPATH=. python benchmarks/task_scans.py --task scooping_grains --shipped --families bowl,mug,ladle \
        --calibration benchmarks/runs/2026-12-24/scooping_calibration.json --out /tmp/scooping_scans_shipped.json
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
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.evaluation import read_labels, tool_family  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.scoring import trial_seed  # noqa: E402
from affordance_core.task import get_task  # noqa: E402
from affordance_core.trials import AGGREGATES  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scans import PRESETS, scan_copy  # noqa: E402  (benchmarks/scans.py)
from task_calibration import _spearman, candidate_task, categories, scores  # noqa: E402  (task_calibration.py)

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"


def judge_copy(job: tuple) -> dict:
    """One tool's scan-like copy, segmented anew, simulated in the world and scored by the outcome and edges
    :func:`plan` gives its family."""
    task_name, path, preset, mass_kg, rating, n_trials, choice, edges, scene = job
    task = candidate_task(task_name, scene)
    started = time.process_time()
    name = path.name.removesuffix("_3dwh.ply")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cloud = scan_copy(load_tool(path), preset, name).replace(labels=None)
            pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), max_pairs=1, task=task_name)
        except ValueError as err:
            return {"tool": path.stem, "preset": preset, "error": str(err)}
    (pair, model), = pairs.models.items()
    seed = trial_seed(pairs.cloud.name, pair, task)
    params = task.world_choices[choice] if task.world_choices else None
    result = task.simulate(model, n_trials, seed=seed, params=params)
    if task.outcome_choices:
        values = [float(task.outcome_choices[choice](t)) for t in result.trials]
    else:
        values = list(result.outcomes)
    score = float(AGGREGATES[task.aggregate](values, task.bin_width, n_trials))
    return {"tool": path.stem, "family": tool_family(path.name), "preset": preset, "rating": rating,
            "segmented": pairs.segmented, "segments": len(pairs.cloud.part_labels), "pair": list(pair), "score": score,
            "category": int(categories(np.array([score]), edges)[0]), "statuses": list(result.statuses),
            "cpu_s": time.process_time() - started}


def plan(task, calibration: dict, shipped: bool) -> tuple[dict, dict, dict]:
    """What each copy is judged by, from the task's calibration (``task_calibration.py``'s JSON): per family the
    world or outcome's name (None: the task has no choice) and the edges, and per tool the clean cloud's score and
    category to compare with. Held out: the family's choices made on the other families, against the clean
    cloud's held-out category. Shipped: the choices made on all families, against its in-sample category; a
    ValueError where those are not what the task ships (``affordance simulate``'s world and edges)."""
    families = calibration["chosen_per_family"]
    if not shipped:
        own = {r["tool"]: {"score": r["held_out_score"], "category": r["held_out_category"]}
               for r in calibration["per_tool"]}
        return own, {f: calibration["chosen_outcome_per_family"][f] or None for f in families}, families
    on_all = tuple(calibration["chosen_on_all"])
    if not np.allclose(on_all, task.category_knots[1:-1]):
        raise ValueError(f"its edges chosen on all families, {on_all}, are not the {task.name} edges shipped")
    if task.outcome_choices or (task.world_choices and calibration["chosen_outcome_on_all"]
                                != next(iter(task.world_choices))):
        raise ValueError(f"its {calibration['choice_of']} chosen on all families is not known to be the one "
                         f"{task.name} ships")
    own = {r["tool"]: {"score": r["score"], "category": int(categories(np.array([r["score"]]), on_all)[0])}
           for r in calibration["per_tool"]}
    return own, {f: calibration["chosen_outcome_on_all"] or None for f in families}, {f: on_all for f in families}


def summarise(rows: list[dict], own: dict[str, dict]) -> dict:
    """Per preset: agreement with people and with the clean cloud's category (:func:`plan`'s), overall and per
    family."""
    out = {}
    for preset in dict.fromkeys(r["preset"] for r in rows):
        these = [r for r in rows if r["preset"] == preset]
        cats = np.array([r["category"] for r in these])
        ratings = np.array([r["rating"] for r in these])
        clean = np.array([own[r["tool"]]["category"] for r in these])
        families = {}
        for family in sorted({r["family"] for r in these}):
            inside = np.array([r["family"] == family for r in these])
            families[family] = {"tools": int(inside.sum()), "exact": float(np.mean(cats[inside] == ratings[inside])),
                                "clean_exact": float(np.mean(clean[inside] == ratings[inside])),
                                "same_as_clean": float(np.mean(cats[inside] == clean[inside])),
                                "categories": "".join(map(str, cats[inside])),
                                "clean_categories": "".join(map(str, clean[inside])),
                                "ratings": "".join(map(str, ratings[inside]))}
        out[preset] = {**scores(cats, ratings), "tools": len(these),
                       "spearman": _spearman(np.array([r["score"] for r in these]), ratings),
                       "same_as_clean": float(np.mean(cats == clean)),
                       "clean": {**scores(clean, ratings),
                                 "spearman": _spearman(np.array([own[r["tool"]]["score"] for r in these]),
                                                       ratings)},
                       "median_cpu_s": float(np.median([r["cpu_s"] for r in these])), "families": families}
    return out


def markdown(summary: dict) -> str:
    unit = summary["unit"]
    lines = [f"# {summary['task']} on scan-like copies of ToolWeb", "",
             f"Command: `{summary['command']}` ({summary['date']}, simulator version {summary['sim_version']}, "
             f"{summary['trials']} trials a copy, {summary['wall_s'] / 60:.1f} minutes)", "",
             "Each copy segmented anew, held by its natural pair, judged "
             + ("in the world and by the edges chosen on all families, as `affordance simulate` does, against the "
                "clean cloud's in-sample category" if summary["shipped"] else
                "with its family held out as the calibration judged the clean cloud")
             + f" (`{summary['calibration']}`)"
             + (f", in its candidate world ({', '.join(f'{k}={v}' for k, v in summary['scene'].items())})"
                if summary.get("scene") else "") + ".", "",
             "| preset | tools | exact vs people | within one | mean abs diff | Spearman | = clean cloud's category "
             "| clean cloud: exact / Spearman | median CPU s a copy |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for preset, s in summary["presets"].items():
        lines.append(f"| {preset} | {s['tools']} | {s['exact']:.0%} | {s['within_one']:.0%} | "
                     f"{s['mean_abs_diff']:.2f} | {s['spearman']:.2f} | {s['same_as_clean']:.0%} | "
                     f"{s['clean']['exact']:.0%} / {s['clean']['spearman']:.2f} | {s['median_cpu_s']:.1f} |")
    for preset, s in summary["presets"].items():
        lines += ["", f"## {preset}: per family", "",
                  "| family | tools | exact | clean exact | = clean | categories | clean's | ratings |",
                  "|---|---:|---:|---:|---:|---|---|---|"]
        lines += [f"| {f} | {v['tools']} | {v['exact']:.0%} | {v['clean_exact']:.0%} | {v['same_as_clean']:.0%} | "
                  f"{v['categories']} | {v['clean_categories']} | {v['ratings']} |" for f, v in s["families"].items()]
    lines += ["", "## Per copy", "", f"| tool | preset | segments | {summary['aggregate']} {unit} | category | "
              f"clean's {unit} | clean's category | rating |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    own = summary["clean_per_tool"]
    lines += [f"| {r['tool']} | {r['preset']} | {r['segments']} | {r['score']:g} | {r['category']} | "
              f"{own[r['tool']]['score']:g} | {own[r['tool']]['category']} | {r['rating']} |"
              for r in summary["per_copy"]]
    if summary["failed"]:
        lines += ["", "Not judged: " + "; ".join(f"{r['tool']} {r['preset']} ({r['error']})"
                                               for r in summary["failed"])]
    return "\n".join(lines) + "\n"


def _refuse(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True, choices=("lifting_pancake", "scooping_grains"))
    parser.add_argument("--calibration", type=Path, required=True, help="task_calibration.py's JSON for the task")
    parser.add_argument("--presets", default="sl_2v_mesh",
                        help=f"comma-separated, of {', '.join(PRESETS)} (clean: the cloud itself, segmented anew)")
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--shipped", action="store_true",
                        help="judge in the world and by the edges chosen on all families (as affordance simulate)")
    parser.add_argument("--families", default=None, help="comma-separated: only these tool families")
    parser.add_argument("--limit", type=int, default=None, help="only the first N tools (for a quick look)")
    args = parser.parse_args()
    task = get_task(args.task)
    presets = args.presets.split(",")
    try:
        calibration = json.loads(args.calibration.read_text())
    except (OSError, ValueError) as err:
        sys.exit(_refuse(f"{args.calibration}: cannot be read as a calibration's JSON ({err})"))
    if calibration.get("task") != task.name:
        sys.exit(_refuse(f"{args.calibration}: the calibration of {calibration.get('task')}, not of {task.name}"))
    if any(p not in PRESETS for p in presets):
        sys.exit(_refuse(f"--presets {args.presets}: each must be one of {', '.join(PRESETS)}"))
    scene = calibration.get("scene") or {}
    if scene and args.shipped:
        sys.exit(_refuse(f"{args.calibration}: the calibration of a candidate world ({scene}), not the world shipped"))
    try:
        task = candidate_task(task.name, scene)
        own, choice_of, edges_of = plan(task, calibration, args.shipped)
    except (KeyError, TypeError, ValueError) as err:
        sys.exit(_refuse(f"{args.calibration}: {err}"))
    families = None if args.families is None else set(args.families.split(","))
    ratings = args.toolweb / task.ratings_csv
    if not ratings.is_file():
        sys.exit(_refuse(f"{ratings}: no such file (--toolweb: ToolWeb's folder with its ratings)"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labelled = read_labels(ratings, args.toolweb)[0]
    labelled = [t for t in labelled if t.path.stem in own
                and (families is None or tool_family(t.path.name) in families)][: args.limit]
    if not labelled:
        sys.exit(_refuse(f"{ratings}: no rated tool of the calibration's"
                         + (f" of the families {args.families}" if args.families else "")))
    jobs = [(task.name, t.path, preset, t.mass_kg, t.rating, calibration["trials"],
             choice_of[tool_family(t.path.name)], tuple(edges_of[tool_family(t.path.name)]), scene)
            for preset in presets for t in labelled]
    started = time.perf_counter()
    rows, failed = [], []
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        for row in pool.imap_unordered(judge_copy, jobs, chunksize=1):
            (failed if "error" in row else rows).append(row)
            if "error" not in row:
                print(f"{row['tool']} {row['preset']}: {row['score']:g} {task.unit}, category {row['category']} "
                      f"(clean {own[row['tool']]['category']}, rating {row['rating']})", flush=True)
    rows.sort(key=lambda r: (presets.index(r["preset"]), r["tool"].lower()))
    summary = {"task": task.name, "unit": task.unit, "aggregate": task.aggregate, "sim_version": task.sim_version,
               "trials": calibration["trials"], "calibration": str(args.calibration), "shipped": args.shipped,
               "scene": scene,
               "presets": summarise(rows, own), "per_copy": rows, "failed": failed,
               "clean_per_tool": {r["tool"]: own[r["tool"]] for r in rows}, "wall_s": time.perf_counter() - started,
               "date": time.strftime("%Y-%m-%d"),
               "command": f"PYTHONPATH=. python benchmarks/task_scans.py --task {task.name} --presets {args.presets} "
                          + ("--shipped " if args.shipped else "")
                          + (f"--families {args.families} " if args.families else "")
                          + f"--calibration {args.calibration} --out {args.out}"}
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(summary, indent=1) + "\n")
    with atomic_path(args.out.with_suffix(".md")) as tmp:
        tmp.write_text(markdown(summary))
    for preset, s in summary["presets"].items():
        print(f"{task.name} {preset}: {s['tools']} tools; exact {s['exact']:.0%} (clean {s['clean']['exact']:.0%}), "
              f"Spearman {s['spearman']:.2f} (clean {s['clean']['spearman']:.2f}), the clean cloud's category "
              f"{s['same_as_clean']:.0%}")
    if failed:
        print(f"{len(failed)} copies not judged", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()

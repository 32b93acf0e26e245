"""Benchmark part segmentation on the labelled ToolWeb clouds.

Each of the 88 ToolWeb clouds with ``segm`` labels is loaded, its labels are
dropped, and it is segmented from geometry alone (normals estimated), with
the default parameters and with ``auto=True``. Reported per cloud and per
class (the file stem before ``_<n>``): the Rand index against the authors'
``segm`` labels (exact, from the contingency table), the number of segments,
and CPU seconds per cloud (``time.process_time`` with one BLAS/OpenMP
thread). For the hammers and the mallet it also checks that the head and the
handle grip (labels read off the pictures, as in tests/core/test_model_fit.py)
come apart: the grip mostly (60%) in one segment, the head mostly outside it.

With ``--noise S`` each ToolWeb cloud first gets Gaussian noise of S times
its longest side per coordinate (noise draw 0), as a scanner noisier than
ToolWeb's would leave it; with ``--noise-draws D`` on draws 0..D-1, and the
table then averages over clouds and draws, and the spread between draws
is reported: how far one draw's mean Rand can move by luck.

With ``--builtin-noise D`` it segments instead the three built-in tools
(8,000 points, their parts known by construction) under Gaussian noise of 1%
of each tool's longest side (``--builtin-shares`` for other levels), on
noise draws 0..D-1 (the tests use draw 0), and reports the Rand index range
and how many draws reach 0.95.

With ``--part-costs C,...`` each cloud is also segmented with ``auto`` at
each extra-part cost (``segment_by_part_cost``: one graph, shared fits), and
the cost is chosen by leaving one tool family out (``evaluation.tool_family``):
the cost with the best mean Rand on the other families is judged on the
held-out one. The table gives each family's held-out mean and the pooled
held-out mean, the figure to quote. With ``--scan PRESET`` each cloud is
first turned into a scan-like copy (``benchmarks/scans.py``'s presets, seeded
by the cloud's name), judged against the labels the scan carried.

Reference: PCL's CPC reached mean Rand 0.62 with its default parameters and
0.76 with voxel 3 mm / seed 15 mm, at 0.2-0.5 s per cloud.

    PYTHONPATH=. python benchmarks/segmentation.py --out /tmp/seg_bench.json
    PYTHONPATH=. python benchmarks/segmentation.py --limit 10
    PYTHONPATH=. python benchmarks/segmentation.py --noise 0.01
    PYTHONPATH=. python benchmarks/segmentation.py --noise 0.01 --noise-draws 2
    PYTHONPATH=. python benchmarks/segmentation.py --builtin-noise 6
    PYTHONPATH=. python benchmarks/segmentation.py --part-costs 0.02,0.03,0.04,0.06,0.08
    PYTHONPATH=. python benchmarks/segmentation.py --scan sl_2v_30k --part-costs 0.02,0.03,0.04,0.06,0.08
    PYTHONPATH=. python benchmarks/segmentation.py --builtin-noise 6 --builtin-shares 0.0025,0.005,0.0075
    PYTHONPATH=. python benchmarks/segmentation.py --compare before.json,after.json

With ``--compare`` it reads two saved runs of the same clouds (two commits,
say) and gives ``auto``'s mean Rand on each, the clouds that moved and the
hammers' head and handle.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from affordance_core.cloud import ToolCloud  # noqa: E402
from affordance_core.errors import ToolDataWarning  # noqa: E402
from affordance_core.evaluation import rand_index, tool_family  # noqa: E402
from affordance_core.io import load_tool  # noqa: E402
from affordance_core.segmentation import segment, segment_by_part_cost  # noqa: E402
from affordance_core.tools import BUILTIN_TOOLS  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scans import PRESETS as SCAN_PRESETS, scan_copy  # noqa: E402  (benchmarks/scans.py)

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
# (grasp, action) = (handle grip, head) labels of the ToolWeb hammers, as in tests/core/test_model_fit.py.
HEAD_HANDLE = {
    "hammer_1": (3, 2), "hammer_2": (4, 1), "hammer_3": (5, 2), "hammer_4": (2, 4), "hammer_5": (2, 4),
    "hammer_6": (5, 4), "hammer_7": (3, 2), "hammer_8": (1, 2), "hammer_9": (2, 1), "mallet_1": (1, 2),
}
MOSTLY = 0.6  # share of a part's points its dominant segment must hold
BUILTIN_SHARES = (0.01,)  # built-in tools' noise, of the longest side (the tests use 0.5% and 1%)


def tool_class(name: str) -> str:
    return re.sub(r"_\d+$", "", name)


def separated(predicted: np.ndarray, truth: np.ndarray, grasp: int, action: int) -> bool:
    """The grip mostly in one segment, and the head mostly outside it.

    The head may itself come in pieces (face, claw, socket): ToolWeb's own
    labels split some heads three ways.
    """
    grip = np.bincount(predicted[truth == grasp])
    if grip.max() < MOSTLY * grip.sum():
        return False
    return bool(np.mean(predicted[truth == action] != grip.argmax()) >= MOSTLY)


def with_noise(cloud: ToolCloud, share: float, draw: int) -> ToolCloud:
    """The cloud with Gaussian noise of ``share`` of its longest side per coordinate (noise draw
    ``draw``), labels and normals dropped."""
    sigma = share * float(cloud.extent_m.max())
    points = cloud.points + np.random.default_rng(draw).normal(0.0, sigma, cloud.points.shape)
    return cloud.replace(points=points, normals=None, labels=None)


def run_one(path: Path, noise_share: float = 0.0, draw: int = 0, part_costs: tuple[float, ...] = (),
            scan_preset: str | None = None) -> dict | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToolDataWarning)
        cloud = load_tool(path)
        if cloud.labels is None:
            return None
        if scan_preset:  # judged against the labels the scan carried from the source
            cloud = scan_copy(cloud, scan_preset, path.name.removesuffix("_3dwh.ply"))
        bare = with_noise(cloud, noise_share, draw) if noise_share else cloud.replace(labels=None)
        name = path.name.removesuffix("_3dwh.ply")
        row = {"name": name, "class": tool_class(name), "points": len(cloud), "draw": draw,
               "true_segments": int(len(cloud.part_labels))}
        for mode, auto in (("default", False), ("auto", True)):
            start = time.process_time()
            labels = segment(bare, auto=auto)
            seconds = time.process_time() - start
            row[mode] = {"rand": rand_index(labels, cloud.labels), "segments": int(labels.max() + 1),
                         "seconds": seconds}
            if name in HEAD_HANDLE:
                row[mode]["head_handle_separated"] = separated(labels, cloud.labels, *HEAD_HANDLE[name])
        if part_costs:
            by_cost = segment_by_part_cost(bare, part_costs)
            row["rand_by_part_cost"] = [rand_index(by_cost[c], cloud.labels) for c in part_costs]
    return row


def part_cost_folds(rows: list[dict], part_costs: tuple[float, ...]) -> str:
    """Leave one tool family out: the part cost with the best mean Rand on the other families, judged on the
    held-out one; the table of held-out means per family, pooled, and the in-sample best beside it."""
    families = np.array([tool_family(r["name"]) for r in rows])
    rand = np.array([r["rand_by_part_cost"] for r in rows])
    held_out = np.empty(len(rows))
    lines = ["| family | clouds | part cost chosen without it | held-out mean Rand |", "|---|---|---|---|"]
    for family in sorted(set(families)):
        mine = families == family
        choice = int(np.argmax(rand[~mine].mean(axis=0)))
        held_out[mine] = rand[mine, choice]
        lines.append(f"| {family} | {mine.sum()} | {part_costs[choice]:g} | {held_out[mine].mean():.3f} |")
    best = int(np.argmax(rand.mean(axis=0)))
    lines.append(f"| **all, held out** | {len(rows)} | | **{held_out.mean():.3f}** |")
    lines.append(f"| all, in sample | {len(rows)} | {part_costs[best]:g} | {rand[:, best].mean():.3f} |")
    lines.append("")
    lines.append("Mean Rand at each part cost: " + ", ".join(f"{c:g}: {m:.3f}" for c, m in
                                                              zip(part_costs, rand.mean(axis=0))))
    return "\n".join(lines)


def joint_part_cost_folds(runs: dict[str, dict]) -> str:
    """``part_cost_folds`` over several saved runs at once (clean clouds and scan-like copies, say): for each
    held-out family, the part cost with the best mean over the runs of each run's mean Rand on the other
    families; the held-out mean of every run, and the product's own auto (its default costs) beside it."""
    costs = {tuple(run["part_costs"]) for run in runs.values()}
    if len(costs) != 1 or not next(iter(costs)):
        raise SystemExit("--joint-folds: the runs must share one non-empty --part-costs list")
    part_costs = next(iter(costs))
    by_run = {name: (np.array([tool_family(r["name"]) for r in run["rows"]]),
                     np.array([r["rand_by_part_cost"] for r in run["rows"]])) for name, run in runs.items()}
    held = {name: np.empty(len(families)) for name, (families, _) in by_run.items()}
    lines = ["| family | part cost chosen without it | " + " | ".join(f"held-out Rand, {n}" for n in runs) + " |",
             "|---|---|" + "---|" * len(runs)]
    for family in sorted(set(np.concatenate([f for f, _ in by_run.values()]))):
        choice = int(np.argmax(np.mean([rand[families != family].mean(axis=0)
                                        for families, rand in by_run.values()], axis=0)))
        cells = []
        for name, (families, rand) in by_run.items():
            mine = families == family
            held[name][mine] = rand[mine, choice]
            cells.append(f"{held[name][mine].mean():.3f}" if mine.any() else "-")
        lines.append(f"| {family} | {part_costs[choice]:g} | " + " | ".join(cells) + " |")
    lines.append("| **all, held out** | | " + " | ".join(f"**{held[n].mean():.3f}**" for n in runs) + " |")
    lines.append("| auto's default costs | | " + " | ".join(
        f"{np.mean([r['auto']['rand'] for r in run['rows']]):.3f}" for run in runs.values()) + " |")
    lines.append("")
    for name, (_, rand) in by_run.items():
        lines.append(f"Mean Rand at each part cost, {name}: " + ", ".join(f"{c:g}: {m:.3f}" for c, m in
                                                                          zip(part_costs, rand.mean(axis=0))))
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["class"], []).append(row)
    lines = ["| class | n | true segs | Rand default | Rand auto | segs default | segs auto | s default | s auto |",
             "|---|---|---|---|---|---|---|---|---|"]

    def line(label, group):
        def mean(mode, key):
            return np.mean([r[mode][key] for r in group])
        return (f"| {label} | {len(group)} | {np.mean([r['true_segments'] for r in group]):.1f} | "
                f"{mean('default', 'rand'):.3f} | {mean('auto', 'rand'):.3f} | "
                f"{mean('default', 'segments'):.1f} | {mean('auto', 'segments'):.1f} | "
                f"{mean('default', 'seconds'):.2f} | {mean('auto', 'seconds'):.2f} |")

    lines += [line(name, group) for name, group in sorted(groups.items())]
    lines.append(line("**all**", rows))
    return "\n".join(lines)


def draw_spread(rows: list[dict], mode: str) -> str:
    """Each draw's mean Rand and, from the SD of a cloud's Rand change between draws, the standard
    errors that luck alone gives one draw's mean and a difference of two draws' means."""
    draws = sorted({r["draw"] for r in rows})
    by_draw = {d: {r["name"]: r[mode]["rand"] for r in rows if r["draw"] == d} for d in draws}
    means = ", ".join(f"draw {d}: {np.mean(list(v.values())):.3f}" for d, v in by_draw.items())
    names = sorted(by_draw[draws[0]])
    change = np.concatenate([[by_draw[b][n] - by_draw[a][n] for n in names] for a, b in zip(draws, draws[1:])])
    return f"{mode}: mean Rand {means}; a cloud's change between draws has SD {np.std(change):.3f}, " \
           f"so one draw's mean carries luck of SE {np.std(change) / np.sqrt(2 * len(names)):.3f} " \
           f"and a difference of two draws' means {np.std(change) / np.sqrt(len(names)):.3f}"


def builtin_noise_table(draws: int, shares: tuple[float, ...] = BUILTIN_SHARES) -> str:
    """Rand index of the built-in tools at each noise share over noise draws 0..draws-1, per mode."""
    lines = [f"| tool, noise (sigma) | defaults: Rand, draws >= 0.95 of {draws} | auto: Rand, draws >= 0.95 |",
             "|---|---|---|"]
    for name, tool in BUILTIN_TOOLS.items():
        truth = tool.cloud(n_points=8000, seed=1)
        for share in shares:
            cells = []
            for auto in (False, True):
                rands = []
                for draw in range(draws):
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", ToolDataWarning)
                        labels = segment(with_noise(truth, share, draw), auto=auto)
                    rands.append(rand_index(labels, truth.labels))
                cells.append(f"{min(rands):.3f}-{max(rands):.3f}, {sum(r >= 0.95 for r in rands)}")
                print(f"{name} {100 * share:g}% {'auto' if auto else 'default'}: "
                      + " ".join(f"{r:.3f}" for r in rands), flush=True)
            sigma_mm = 1e3 * share * float(truth.extent_m.max())
            lines.append(f"| {name}, {100 * share:g}% ({sigma_mm:.1f} mm) | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def compare_runs(before: dict, after: dict) -> str:
    """Two saved runs (--out) of the same clouds, e.g. two commits: auto's mean Rand on the clouds (draw 0)
    both hold, the clouds whose Rand moved, and head and handle apart."""
    def by_name(run):
        return {r["name"]: r for r in run["rows"] if r.get("draw", 0) == 0}

    for field in ("noise_share", "scan"):
        if before.get(field) != after.get(field):
            raise SystemExit(f"the runs differ in {field}: {before.get(field)} and {after.get(field)}")
    old, new = by_name(before), by_name(after)
    names = [n for n in new if n in old]
    if not names:
        raise SystemExit("the two runs share no clouds")
    moved = [(n, old[n]["auto"]["rand"], new[n]["auto"]["rand"]) for n in names
             if abs(old[n]["auto"]["rand"] - new[n]["auto"]["rand"]) > 1e-9]
    hammers = [n for n in names if "head_handle_separated" in old[n]["auto"]]
    apart = [f"{sum(1 for n in hammers if run[n]['auto']['head_handle_separated'])} of {len(hammers)}"
             for run in (old, new)]
    lines = ["| `auto`, draw 0 | before | after |", "|---|---:|---:|",
             f"| mean Rand, {len(names)} clouds | {np.mean([old[n]['auto']['rand'] for n in names]):.3f} "
             f"| {np.mean([new[n]['auto']['rand'] for n in names]):.3f} |",
             f"| segments | {np.mean([old[n]['auto']['segments'] for n in names]):.2f} "
             f"| {np.mean([new[n]['auto']['segments'] for n in names]):.2f} |",
             f"| head and handle apart | {apart[0]} | {apart[1]} |", "",
             f"{len(moved)} clouds moved, {sum(1 for _, a, b in moved if b > a)} up: "
             + ", ".join(f"{n} {a:.3f} -> {b:.3f}" for n, a, b in moved)]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=TOOLWEB, help="ToolWeb folder")
    parser.add_argument("--limit", type=int, default=None, help="only the first N labelled clouds")
    parser.add_argument("--only", default="", help="comma-separated name prefixes (e.g. hammer,mallet)")
    parser.add_argument("--out", type=Path, default=None, help="write per-cloud results as JSON")
    parser.add_argument("--noise", type=float, metavar="S", default=0.0,
                        help="Gaussian noise added to each ToolWeb cloud, as a share of its longest side")
    parser.add_argument("--noise-draws", type=int, metavar="D", default=1,
                        help="with --noise: noise draws 0..D-1 of each cloud")
    parser.add_argument("--builtin-noise", type=int, metavar="D", default=0,
                        help="instead: the built-in tools on D noise draws (at 1%% noise or --builtin-shares)")
    parser.add_argument("--scan", choices=[p for p in SCAN_PRESETS if SCAN_PRESETS[p]],
                        help="segment a scan-like copy of each cloud (benchmarks/scans.py's presets) instead")
    parser.add_argument("--part-costs", default="", metavar="C,...",
                        help="also segment with auto at each of these part costs and choose one by leaving one "
                             "tool family out")
    parser.add_argument("--builtin-shares", default=",".join(map(str, BUILTIN_SHARES)), metavar="S,...",
                        help="with --builtin-noise: the noise levels, as shares of the longest side")
    parser.add_argument("--joint-folds", default="", metavar="A.json,B.json",
                        help="instead: choose one part cost by family folds over saved --part-costs runs (--out) "
                             "together, e.g. clean clouds and scan-like copies")
    parser.add_argument("--compare", default="", metavar="BEFORE.json,AFTER.json",
                        help="instead: compare two saved runs (--out) of the same clouds")
    args = parser.parse_args()
    if args.compare:
        paths = [Path(p) for p in args.compare.split(",") if p]
        if len(paths) != 2:
            parser.error("--compare takes two saved runs, BEFORE.json,AFTER.json")
        print(compare_runs(*(json.loads(p.read_text()) for p in paths)))
        return
    if args.joint_folds:
        paths = [Path(p) for p in args.joint_folds.split(",") if p]
        print(joint_part_cost_folds({p.stem: json.loads(p.read_text()) for p in paths}))
        return
    if args.builtin_noise and args.noise:
        parser.error("--noise applies to the ToolWeb clouds; --builtin-noise sets the built-in tools' own")
    if args.noise_draws < 1 or (args.noise_draws > 1 and not args.noise):
        parser.error("--noise-draws needs --noise and at least 1 draw")
    try:
        shares = tuple(float(s) for s in args.builtin_shares.split(","))
    except ValueError:
        parser.error(f"--builtin-shares: not a comma-separated list of numbers: {args.builtin_shares}")
    if not all(0 < s < 1 for s in shares):
        parser.error(f"--builtin-shares: each share must lie in (0, 1): {args.builtin_shares}")
    if shares != BUILTIN_SHARES and not args.builtin_noise:
        parser.error("--builtin-shares needs --builtin-noise")
    if args.builtin_noise:
        print("\n" + builtin_noise_table(args.builtin_noise, shares))
        return
    try:
        part_costs = tuple(float(c) for c in args.part_costs.split(",") if c)
    except ValueError:
        parser.error(f"--part-costs: not a comma-separated list of numbers: {args.part_costs}")

    rows = []
    prefixes = [p for p in args.only.split(",") if p]
    for path in sorted(args.data.glob("*_3dwh.ply")):
        if prefixes and not any(path.name.startswith(p) for p in prefixes):
            continue
        if args.limit and len(rows) >= args.limit * args.noise_draws:
            break
        for draw in range(args.noise_draws):
            row = run_one(path, args.noise, draw, part_costs, args.scan)
            if row is None:
                break
            rows.append(row)
            print(f"{row['name']:16s} {f'draw {draw} ' if args.noise_draws > 1 else ''}true {row['true_segments']}  "
                  f"default {row['default']['rand']:.3f} ({row['default']['segments']})  "
                  f"auto {row['auto']['rand']:.3f} ({row['auto']['segments']})  "
                  f"{row['default']['seconds']:.2f}/{row['auto']['seconds']:.2f} s", flush=True)
    if not rows:
        raise SystemExit(f"no labelled clouds under {args.data}")
    print()
    print(table(rows))
    hammers = [r for r in rows if r["name"] in HEAD_HANDLE]
    if hammers:
        print()
        for mode in ("default", "auto"):
            ok = [r for r in hammers if r[mode]["head_handle_separated"]]
            missed = [r["name"] + (f" (draw {r['draw']})" if args.noise_draws > 1 else "")
                      for r in hammers if not r[mode]["head_handle_separated"]]
            print(f"head/handle separated ({mode}): {len(ok)}/{len(hammers)}"
                  + (" clouds x draws" if args.noise_draws > 1 else "")
                  + (f"; missed: {', '.join(missed)}" if missed else ""))
    if args.noise_draws > 1:
        print()
        for mode in ("default", "auto"):
            print(draw_spread(rows, mode))
    if part_costs:
        print("\n" + part_cost_folds(rows, part_costs))
    worst = max(r["auto"]["seconds"] for r in rows)
    print(f"\nslowest cloud, auto: {worst:.2f} s")
    if args.out:
        args.out.write_text(json.dumps({"noise_share": args.noise, "noise_draws": args.noise_draws, "scan": args.scan,
                                        "part_costs": part_costs, "rows": rows},
                                       indent=1))


if __name__ == "__main__":
    main()

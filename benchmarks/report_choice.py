"""Choose between two ways of training a predictor by family folds, from their evaluation reports.

Two ``affordance evaluate`` reports of the same tools (``report.json``), one
predictor trained two ways (say MB+IM with and without ``offset_bounds``),
each tool judged by a fold that never saw its family. For each family in
turn, the way whose categories agree more often with the target on the
other families is chosen, and the held-out family is judged with it; the
figure is the share of tools agreeing so, against the simulator's category
and against people's rating. A way chosen for every family is chosen
without looking at any family it is judged on.

With ``--preset P`` the two files are ``benchmarks/scans.py --simulate
--out`` results instead, and the tools are their rated scan copies of
preset P, judged against the simulator at the pair held (scan copies have
no ratings of their own).

    PYTHONPATH=. python benchmarks/report_choice.py /tmp/free/report/report.json reports/toolweb/report.json
    PYTHONPATH=. python benchmarks/report_choice.py --preset sl_2v_mesh A.json B.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def fail(message: str) -> None:
    """Bad input: one line on stderr, exit status 2."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def categories(path: Path, predictor: str) -> dict[str, tuple[str, int, int, int]]:
    """Per tool judged by all three: its class, the predictor's, the simulator's category and the rating."""
    try:
        report = json.loads(path.read_text())
        tools = report["tools"]
    except (OSError, ValueError, KeyError) as error:
        fail(f"{path}: not an evaluation report ({error})")
    return {t["tool"]: (t["class"], t["judges"][predictor]["category"], t["judges"]["simulator"]["category"],
                        t["rating"])
            for t in tools if predictor in t["judges"] and "simulator" in t["judges"]}


def scan_categories(path: Path, preset: str) -> dict[str, tuple[str, int, int, None]]:
    """Per rated scan copy of ``preset`` simulated (``benchmarks/scans.py --simulate --out``): its class, MB+IM's
    and the simulator's category, and no rating."""
    from affordance_core.evaluation import tool_class

    try:
        rows = json.loads(path.read_text())["rows"]
        judged = {r["name"]: r["presets"][preset] for r in rows if preset in r["presets"]}
    except (OSError, ValueError, KeyError, TypeError) as error:
        fail(f"{path}: not a benchmarks/scans.py result ({error})")
    if not judged:
        fail(f"{path}: holds no copies of preset {preset}")
    return {name: (tool_class(name), q["category"], q["sim_category"], None)
            for name, q in judged.items() if q.get("sim_category") is not None and q.get("category") is not None}


def held_out_choice(classes: np.ndarray, ways: list[np.ndarray], target: np.ndarray) -> tuple[float, list[int]]:
    """The share of tools agreeing with ``target`` when each family is judged by the way (an index into
    ``ways``, categories per tool) agreeing most on the other families (ties: the first), and the choices."""
    agree = np.zeros(len(target), dtype=bool)
    chosen = []
    for family in sorted(set(classes)):
        held = classes == family
        best = int(np.argmax([np.mean(way[~held] == target[~held]) for way in ways]))
        chosen.append(best)
        agree[held] = ways[best][held] == target[held]
    return float(agree.mean()), chosen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs=2, type=Path, help="report.json of way A, then of way B")
    parser.add_argument("--predictor", default="MB+IM")
    parser.add_argument("--preset", help="the files are benchmarks/scans.py results: judge this preset's copies")
    args = parser.parse_args()
    if args.preset and args.predictor != "MB+IM":
        parser.error("--preset judges scans.py's MB+IM fold ensembles: --predictor does not apply")
    a, b = ((scan_categories(path, args.preset) if args.preset else categories(path, args.predictor))
            for path in args.reports)
    names = sorted(set(a) & set(b))
    if not names or any(a[n][2:] != b[n][2:] for n in names):
        fail("the reports must judge the same tools with the same simulator and ratings")
    classes = np.array([a[n][0] for n in names])
    ways = [np.array([r[n][1] for n in names]) for r in (a, b)]
    print(f"{len(names)} tools of {len(set(classes))} families; A = {args.reports[0]}, B = {args.reports[1]}\n")
    print("| target | A | B | chosen by family folds | B chosen for |")
    print("|---|---:|---:|---:|---:|")
    for label, column in (("the simulator's category", 2), ("people's rating", 3))[:1 if args.preset else 2]:
        target = np.array([a[n][column] for n in names])
        share, chosen = held_out_choice(classes, ways, target)
        print(f"| {label} | {np.mean(ways[0] == target):.1%} | {np.mean(ways[1] == target):.1%} | {share:.1%} "
              f"| {sum(chosen)} of {len(chosen)} families |")


if __name__ == "__main__":
    main()

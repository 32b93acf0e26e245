"""Benchmark the mass a tool is given without ``--mass``: the volume its scan encloses times steel.

For every ToolWeb tool of a metal family (forks, knives, spoons, pans and
skillets, ladles: ``evaluation.tool_family``) with a measured mass in
``groundtruth_hammering_nail.csv``, the guess is ``volume.enclosed_volume_m3``
times stainless steel's density, on the clean cloud and, with ``--scan``, on
a scan-like copy. The voxel edge is the one constant: it is chosen by
leave-one-family-out cross-validation (the edge that puts most tools of the
other families within a factor of 2 of their measured mass, ties to the
smaller median |log ratio|), and each family is judged on the edge chosen
without it. Reported: the held-out share within a factor of 2, the median
ratio guess/measured, per family and pooled; the in-sample figure beside
it; the old default (solid fitted superquadrics times steel) with
``--old``; and the median CPU seconds of one volume.

    PYTHONPATH=. python benchmarks/mass.py --old --out benchmarks/mass.json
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
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from affordance_core.errors import ToolDataWarning  # noqa: E402
from affordance_core.evaluation import read_masses, tool_class, tool_family  # noqa: E402
from affordance_core.io import load_tool  # noqa: E402
from affordance_core.materials import density_kg_m3  # noqa: E402
from affordance_core.volume import BOUNDARY_WEIGHT, VOXEL_M, enclosed_volume_m3  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
METAL_FAMILIES = ("tablefork", "knife", "spoon", "fryingpan", "ladle")
ISSUE_CLASSES = ("tablefork", "tableknife", "tablespoon", "spoon", "fryingpan", "skillet", "ladle")
"""Issue 17's classes: cutlery, pans, skillets and ladles (the knives without the kitchen knives)."""
VOXELS_M = (0.00075, 0.001, 0.00125, 0.0015, 0.002, 0.0025, 0.003)
WEIGHTS = (0.5, 1.0)
GRID = [(v, w) for w in WEIGHTS for v in VOXELS_M]
MATERIAL = "stainless_steel"


def metal_tools() -> list[tuple[Path, float]]:
    masses = read_masses(TOOLWEB / "groundtruth_hammering_nail.csv")
    files = sorted(TOOLWEB.glob("*.ply"), key=lambda p: p.name.lower())
    return [(p, masses[p.stem.lower()]) for p in files
            if p.stem.lower() in masses and tool_family(p.name) in METAL_FAMILIES]


def old_guess_kg(path: Path) -> float:
    """The previous default: solid fitted superquadrics (segmented when unlabelled) times steel."""
    from affordance_core.model import fit_parts
    from affordance_core.segmentation import segment

    cloud = load_tool(path)
    if cloud.labels is None:
        cloud = cloud.replace(labels=segment(cloud, auto=True))
    parts, _ = fit_parts(cloud)
    return density_kg_m3(MATERIAL) * sum(sq.volume for sq in parts.values())


def within_2(ratios: np.ndarray) -> float:
    return float(np.mean((ratios >= 0.5) & (ratios <= 2.0)))


def choose_voxel(ratios: np.ndarray) -> int:
    """Index of the voxel edge with most ratios within 2 (rows: tools, columns: edges)."""
    share = np.mean((ratios >= 0.5) & (ratios <= 2.0), axis=0)
    spread = np.abs(np.median(np.log(ratios), axis=0))
    return int(np.lexsort((spread, -share))[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", action="store_true", help="also the old default (segment and fit every tool)")
    parser.add_argument("--out", type=Path, help="write the rows and the table as JSON")
    args = parser.parse_args()
    warnings.simplefilter("ignore", ToolDataWarning)
    density = density_kg_m3(MATERIAL)

    rows, seconds = [], []
    for path, mass in metal_tools():
        points = load_tool(path).points
        guesses = []
        for voxel_m, weight in GRID:
            start = time.process_time()
            guesses.append(density * enclosed_volume_m3(points, voxel_m, weight))
            if (voxel_m, weight) == (VOXEL_M, BOUNDARY_WEIGHT):
                seconds.append(time.process_time() - start)
        row = {"tool": path.stem, "class": tool_class(path.name), "family": tool_family(path.name), "mass_kg": mass,
               "guess_kg": guesses}
        if args.old:
            row["old_kg"] = old_guess_kg(path)
        rows.append(row)
        print(f"{path.stem:24s} {mass:6.3f} kg  " + " ".join(f"{g:6.3f}" for g in guesses), flush=True)

    ratios = np.array([r["guess_kg"] for r in rows]) / np.array([[r["mass_kg"]] for r in rows])
    families = np.array([r["family"] for r in rows])
    held_out = np.empty(len(rows))
    lines = ["| family | tools | voxel chosen without it (mm) | held-out within x2 | held-out median ratio |",
             "|---|---|---|---|---|"]
    for family in METAL_FAMILIES:
        mine = families == family
        choice = choose_voxel(ratios[~mine])
        held_out[mine] = ratios[mine, choice]
        lines.append(f"| {family} | {mine.sum()} | {GRID[choice][0] * 1000:g} x{GRID[choice][1]:g} | {within_2(held_out[mine]):.0%} "
                     f"| {np.median(held_out[mine]):.2f} |")
    issue = np.isin([r["class"] for r in rows], ISSUE_CLASSES)
    lines.append(f"| cutlery, pans, skillets, ladles, held out | {issue.sum()} | | {within_2(held_out[issue]):.0%} "
                 f"| {np.median(held_out[issue]):.2f} |")
    everywhere = choose_voxel(ratios)
    lines.append(f"| **all, held out** | {len(rows)} | | **{within_2(held_out):.0%}** | {np.median(held_out):.2f} |")
    lines.append(f"| all, in sample (voxel {GRID[everywhere][0] * 1000:g} x{GRID[everywhere][1]:g} mm) | {len(rows)} | "
                 f"| {within_2(ratios[:, everywhere]):.0%} | {np.median(ratios[:, everywhere]):.2f} |")
    if args.old:
        old = np.array([r["old_kg"] for r in rows]) / np.array([r["mass_kg"] for r in rows])
        lines.append(f"| old default (solid superquadrics) | {len(rows)} | | {within_2(old):.0%} "
                     f"| {np.median(old):.2f} |")
    per_edge = " ".join(f"{v * 1000:g} mm x{w:g} {within_2(ratios[:, j]):.0%};" for j, (v, w) in enumerate(GRID))
    lines += ["", f"In sample, each voxel edge: {per_edge}",
              f"CPU seconds per volume at the chosen edge: median {statistics.median(seconds):.3f}, "
              f"max {max(seconds):.3f} ({len(rows)} tools, {MATERIAL} {density:.0f} kg/m^3)"]
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.write_text(json.dumps({"voxels_m": VOXELS_M, "rows": rows, "table": table}, indent=1) + "\n")


if __name__ == "__main__":
    main()

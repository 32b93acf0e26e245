"""Benchmark superquadric fitting on random shapes under noise, outliers and partial views.

For each random superquadric (e1, e2 in [0.1, 1.9], semi-axes log-uniform in
[0.005, 0.15] m with aspect ratio <= 10, random pose, half of them tapered with
|K| <= 0.8), 2,000 area-uniform surface points are drawn and fitted under:

- clean;
- Gaussian noise, sigma = 2% and 5% of mean(a), per coordinate;
- 20% uniform outliers: 400 of the 2,000 points replaced by uniform points in the
  points' bounding box enlarged by 50% about its centre;
- one-sided view: the points whose outward normal faces a random view
  direction (dot > 0), plus 2% noise.

Reported per condition: median IoU (Monte Carlo with the inside-outside test,
100,000 points in the union of both bounding boxes), share of fits with
IoU >= 0.9, how many of the misses (IoU < 0.9) are ambiguous, median
symmetric Chamfer distance (mean of the two mean nearest-neighbour distances
from 5,000 surface samples of each to 50,000 of the other, m) and the median
time per fit on one core, ms: the fitting thread's CPU time
(``time.thread_time``), with OMP_NUM_THREADS and the other BLAS thread counts
set to 1 before numpy is imported, so it counts one core's work and not the
time spent waiting while other processes share the machine.

A miss is ambiguous when the fit lies as close to the points as the true
shape does (RMS Euclidean point-to-surface distance, to 300,000 surface
samples, within 1%; with outliers, of the 80% of points nearest each
surface): the points barely favour the truth, if at all, so the miss is
not a search failure of the fitter.

    PYTHONPATH=. python benchmarks/fit_superquadrics.py --n-shapes 60 --seed 0
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from affordance_core.fitting import fit_superquadric  # noqa: E402
from affordance_core.superquadric import Superquadric  # noqa: E402

N_POINTS = 2000
CONDITIONS = ("clean", "noise 2%", "noise 5%", "outliers 20%", "one-sided + 2%")
AMBIGUOUS_RMS = 1.01
"""A miss is ambiguous when the fit lies as close to the points as the true shape (RMS within 1%)."""
TARGET_IOU = {"clean": 0.98, "noise 2%": 0.98, "noise 5%": 0.96, "outliers 20%": 0.97, "one-sided + 2%": 0.95}


def random_superquadric(rng: np.random.Generator, tapered: bool) -> Superquadric:
    while True:
        a = np.exp(rng.uniform(np.log(0.005), np.log(0.15), 3))
        if a.max() / a.min() <= 10.0:
            break
    e1, e2 = rng.uniform(0.1, 1.9, 2)
    kx, ky = rng.uniform(-0.8, 0.8, 2) if tapered else (0.0, 0.0)
    return Superquadric(
        a1=a[0], a2=a[1], a3=a[2], e1=e1, e2=e2, kx=kx, ky=ky,
        rotation=Rotation.random(random_state=rng).as_matrix(),
        translation=rng.uniform(-0.5, 0.5, 3),
    )


def make_points(sq: Superquadric, condition: str, rng: np.random.Generator) -> np.ndarray:
    scale = float(np.mean(sq.scale))
    if condition == "one-sided + 2%":
        dense = sq.sample_surface(2 * N_POINTS, seed=rng)
        view = rng.normal(size=3)
        visible = dense[sq.surface_normals(dense) @ view > 0.0]
        pts = visible[rng.choice(len(visible), size=min(N_POINTS, len(visible)), replace=False)]
        return pts + rng.normal(scale=0.02 * scale, size=pts.shape)
    pts = sq.sample_surface(N_POINTS, seed=rng)
    if condition == "noise 2%":
        return pts + rng.normal(scale=0.02 * scale, size=pts.shape)
    if condition == "noise 5%":
        return pts + rng.normal(scale=0.05 * scale, size=pts.shape)
    if condition == "outliers 20%":
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        mid, half = 0.5 * (lo + hi), 0.75 * (hi - lo)
        n_out = N_POINTS // 5
        idx = rng.choice(N_POINTS, size=n_out, replace=False)
        pts = pts.copy()
        pts[idx] = rng.uniform(mid - half, mid + half, size=(n_out, 3))
        return pts
    return pts


def iou(a: Superquadric, b: Superquadric, rng: np.random.Generator, n: int = 100_000) -> float:
    va, vb = a.mesh(32, 64)[0], b.mesh(32, 64)[0]
    both = np.vstack([va, vb])
    lo, hi = both.min(axis=0), both.max(axis=0)
    pad = 0.02 * (hi - lo)
    samples = rng.uniform(lo - pad, hi + pad, size=(n, 3))
    in_a, in_b = a.contains(samples), b.contains(samples)
    union = np.count_nonzero(in_a | in_b)
    return float(np.count_nonzero(in_a & in_b) / union) if union else 0.0


def chamfer(a: Superquadric, b: Superquadric, n: int = 5000, n_ref: int = 50_000) -> float:
    """Symmetric Chamfer distance, m: n samples of each surface against n_ref of the other."""
    qa, qb = a.sample_surface(n, seed=1), b.sample_surface(n, seed=2)
    ra, rb = a.sample_surface(n_ref, seed=3), b.sample_surface(n_ref, seed=4)
    return float(0.5 * (cKDTree(rb).query(qa)[0].mean() + cKDTree(ra).query(qb)[0].mean()))


def rms_distance(sq: Superquadric, pts: np.ndarray, keep: float = 1.0, n: int = 300_000) -> float:
    """RMS Euclidean distance (m) of the ``keep`` share of the points nearest the surface, to its
    nearest of n dense samples."""
    d = np.sort(cKDTree(sq.sample_surface(n, seed=1)).query(pts)[0])
    return float(np.sqrt(np.mean(d[: max(1, int(round(keep * len(d))))] ** 2)))


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n-shapes", type=int, default=60, help="random shapes per condition")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the results as JSON here")
    parser.add_argument("--conditions", nargs="*", default=list(CONDITIONS), choices=CONDITIONS)
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    shapes = [random_superquadric(rng, tapered=i % 2 == 1) for i in range(args.n_shapes)]
    fit_superquadric(shapes[0].sample_surface(500, seed=0))  # warm-up (imports, caches)
    results: dict = {"n_shapes": args.n_shapes, "seed": args.seed, "n_points": N_POINTS, "conditions": {}}
    for condition in args.conditions:
        c_rng = np.random.default_rng([args.seed, CONDITIONS.index(condition)])
        ious, chamfers, times, worst = [], [], [], []
        for i, sq in enumerate(shapes):
            pts = make_points(sq, condition, c_rng)
            start = time.thread_time()
            fit = fit_superquadric(pts, seed=i)
            times.append(1e3 * (time.thread_time() - start))
            ious.append(iou(sq, fit, c_rng))
            chamfers.append(chamfer(sq, fit))
            if ious[-1] < 0.9:
                keep = 0.8 if condition == "outliers 20%" else 1.0  # the outliers fit no surface
                rms_true, rms_fit = rms_distance(sq, pts, keep), rms_distance(fit, pts, keep)
                worst.append({"shape": i, "iou": round(ious[-1], 3), "true": repr(sq), "fit": repr(fit),
                              "rms_true_m": rms_true, "rms_fit_m": rms_fit,
                              "ambiguous": bool(rms_fit <= AMBIGUOUS_RMS * rms_true)})
        ious_arr = np.array(ious)
        results["conditions"][condition] = {
            "median_iou": float(np.median(ious_arr)),
            "share_iou_ge_0.9": float(np.mean(ious_arr >= 0.9)),
            "median_iou_tapered": float(np.median(ious_arr[1::2])),
            "share_iou_ge_0.9_tapered": float(np.mean(ious_arr[1::2] >= 0.9)),
            "median_chamfer_m": float(np.median(chamfers)),
            "median_ms": float(np.median(times)),
            "p90_ms": float(np.percentile(times, 90)),
            "target_median_iou": TARGET_IOU[condition],
            "below_0.9": worst,
            "ambiguous_misses": sum(w["ambiguous"] for w in worst),
        }
    print_table(results)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


def print_table(results: dict) -> None:
    print(f"\n{results['n_shapes']} shapes, {results['n_points']} points each, seed {results['seed']}, one core\n")
    print("| condition | median IoU (target) | IoU >= 0.9 | tapered: median IoU / >= 0.9 | median Chamfer (mm) "
          "| median ms (p90) | misses: ambiguous |")
    print("|---|---|---|---|---|---|---|")
    for name, r in results["conditions"].items():
        print(
            f"| {name} | {r['median_iou']:.3f} ({r['target_median_iou']:.2f}) | {100 * r['share_iou_ge_0.9']:.0f}% "
            f"| {r['median_iou_tapered']:.3f} / {100 * r['share_iou_ge_0.9_tapered']:.0f}% "
            f"| {1e3 * r['median_chamfer_m']:.2f} | {r['median_ms']:.0f} ({r['p90_ms']:.0f}) "
            f"| {r['ambiguous_misses']} of {len(r['below_0.9'])} |"
        )


if __name__ == "__main__":
    main()

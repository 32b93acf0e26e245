"""Benchmark training and scoring: seconds to train each predictor ensemble, seconds to score a scan.

Training: each predictor's ensemble (``--members`` nets, Levenberg-Marquardt)
on its rows of a stored dataset, ``--repeats`` times, CPU time on one core.
Scoring: ``affordance score``'s work (load, segment when unlabelled, fit every
part, position each plausible pair, predict with every shipped predictor), and
the same with every scan segmented anew (``--resegment``), on
ToolWeb scans of about 30k points, CPU time on one core (one BLAS thread, so a
busy machine does not inflate it) and wall time. Medians.

    PYTHONPATH=. python benchmarks/predictors.py --dataset broad --repeats 3 --tools 12
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from affordance_core.io import load_tool  # noqa: E402
from affordance_core.learning import PREDICTOR_SPECS, train_predictor  # noqa: E402
from affordance_core.scoring import pair_models, predict_pairs  # noqa: E402
from storage.dataset import read_dataset  # noqa: E402
from storage.registry import load_predictor, shipped_names  # noqa: E402
from tasks.learn import training_rows  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="default", help="dataset for MB+IM (the thesis' three use 'default')")
    parser.add_argument("--store", default=None)
    parser.add_argument("--members", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tools", type=int, default=12, help="ToolWeb scans to score (every k-th file)")
    args = parser.parse_args()

    print("| predictor | dataset | rows | members | median train s (CPU, 1 core) |")
    print("| --- | --- | --- | --- | --- |")
    for name, spec in PREDICTOR_SPECS.items():
        dataset = args.dataset if spec.bases is None else "default"
        x, y, _, _ = training_rows(read_dataset(dataset, args.store), spec)
        times = []
        for _ in range(args.repeats):
            start = time.process_time()
            train_predictor(name, spec.inputs, x, y, members=args.members)
            times.append(time.process_time() - start)
        print(f"| {name} | {dataset} | {len(x)} | {args.members} | {statistics.median(times):.2f} |")

    predictors = [load_predictor(n, args.store) for n in shipped_names()]
    files = sorted(TOOLWEB.glob("*_3dwh.ply"))
    files = files[:: max(1, len(files) // args.tools)][: args.tools]
    rows = []
    for path in files:
        start, cpu = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cloud = load_tool(path)
            pairs = pair_models(cloud, density_kg_m3=7900.0)
        predict_pairs(pairs, predictors)
        cpu_s, wall_s = time.process_time() - cpu, time.perf_counter() - start
        cpu = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            predict_pairs(pair_models(cloud, density_kg_m3=7900.0, resegment=True), predictors)
        rows.append((path.stem, len(cloud), pairs.segmented, cpu_s, wall_s, time.process_time() - cpu))
    print()
    print("| tool | points | segmented | score CPU s | wall s | CPU s, segmented anew |")
    print("| --- | --- | --- | --- | --- | --- |")
    for stem, n, segmented, cpu_s, wall_s, reseg_s in rows:
        print(f"| {stem} | {n} | {'yes' if segmented else 'no'} | {cpu_s:.2f} | {wall_s:.2f} | {reseg_s:.2f} |")
    print(f"\nscoring: median {statistics.median(r[3] for r in rows):.2f} s CPU (max {max(r[3] for r in rows):.2f}), "
          f"median {statistics.median(r[4] for r in rows):.2f} s wall; segmenting every scan anew: median "
          f"{statistics.median(r[5] for r in rows):.2f} s CPU (max {max(r[5] for r in rows):.2f}); "
          f"over {len(rows)} ToolWeb scans "
          f"({', '.join(shipped_names())})")


if __name__ == "__main__":
    main()

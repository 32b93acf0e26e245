"""Benchmark training and scoring: seconds to train each predictor ensemble, seconds to score a scan.

Training: each predictor's ensemble (``--members`` nets, Levenberg-Marquardt)
on its rows of a stored dataset, ``--repeats`` times, CPU time on one core.
Scoring: ``affordance score``'s work (load, segment when unlabelled, fit every
part, position each plausible pair, predict with every shipped predictor), and
the same with every scan segmented anew (``--resegment``), on
ToolWeb scans of about 30k points, CPU time on one core (one BLAS thread, so a
busy machine does not inflate it) and wall time. Medians.

Start-up: the median wall time of ``affordance --help`` and of a fresh
interpreter importing what ``score`` needs (and whether torch, MuJoCo or
open3d came with it). With ``--scan PRESET`` the scans scored are
scan-like copies (``benchmarks/scans.py``'s presets, labels dropped, so each
is segmented), the stand-in for a robot's scan. A file's mass is guessed as
``score`` guesses it (``mass.tool_mass``), inside the timing.

    PYTHONPATH=. python benchmarks/predictors.py --dataset broad --repeats 3 --tools 12
    PYTHONPATH=. python benchmarks/predictors.py --no-training --scan sl_2v_30k --tools 12
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from affordance_core.io import load_tool  # noqa: E402
from affordance_core.learning import PREDICTOR_SPECS, train_predictor  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.scoring import predict_pairs  # noqa: E402
from storage.dataset import read_dataset  # noqa: E402
from storage.registry import load_predictor, shipped_names  # noqa: E402
from affordance_core.learning import training_rows  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scans import PRESETS as SCAN_PRESETS, scan_copy  # noqa: E402  (benchmarks/scans.py)

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
SCORE_IMPORTS = ("import sys, affordance.cli, affordance_core.scoring, affordance_core.segmentation, "
                 "affordance_core.mass, storage.registry; "
                 "print(','.join(m for m in ('torch', 'mujoco', 'open3d') if m in sys.modules))")


def startup(repeats: int) -> None:
    """Median wall seconds of ``affordance --help`` and of importing what ``score`` needs, fresh each time."""
    def timed(args):
        walls, out = [], ""
        for _ in range(repeats):
            start = time.perf_counter()
            out = subprocess.run([sys.executable, *args], capture_output=True, text=True, check=True).stdout
            walls.append(time.perf_counter() - start)
        return statistics.median(walls), out.strip()

    help_s, _ = timed(["-m", "affordance", "--help"])
    imports_s, heavy = timed(["-c", SCORE_IMPORTS])
    print(f"start-up: affordance --help {help_s:.2f} s, score's imports {imports_s:.2f} s wall "
          f"(median of {repeats}; heavy modules imported: {heavy or 'none'})\n")


def score_cpu(cloud, predictors, resegment: bool = False):
    """(CPU s, wall s, pairs) of ``affordance score``'s work on one cloud, its mass guessed."""
    start, cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pairs = tool_pairs(cloud, tool_mass(cloud), resegment=resegment)
    predict_pairs(pairs, predictors)
    return time.process_time() - cpu, time.perf_counter() - start, pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="default", help="dataset for MB+IM (the thesis' three use 'default')")
    parser.add_argument("--store", default=None)
    parser.add_argument("--members", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tools", type=int, default=12, help="ToolWeb scans to score (every k-th file)")
    parser.add_argument("--no-training", action="store_true", help="skip the training times")
    parser.add_argument("--scan", choices=[p for p in SCAN_PRESETS if SCAN_PRESETS[p]],
                        help="score scan-like copies of the ToolWeb clouds instead (segmented, labels dropped)")
    parser.add_argument("--startup-repeats", type=int, default=5)
    args = parser.parse_args()
    startup(args.startup_repeats)

    print("| predictor | dataset | rows | members | median train s (CPU, 1 core) |")
    print("| --- | --- | --- | --- | --- |")
    for name, spec in ({} if args.no_training else PREDICTOR_SPECS).items():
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
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cloud = load_tool(path)
            if args.scan:
                cloud = scan_copy(cloud, args.scan, path.name.removesuffix("_3dwh.ply")).replace(labels=None)
        cpu_s, wall_s, pairs = score_cpu(cloud, predictors)
        reseg_s = cpu_s if pairs.segmented else score_cpu(cloud, predictors, resegment=True)[0]
        rows.append((path.stem, len(cloud), pairs.segmented, cpu_s, wall_s, reseg_s))
    print()
    print("| tool | points | segmented | score CPU s | wall s | CPU s, segmented anew |")
    print("| --- | --- | --- | --- | --- | --- |")
    for stem, n, segmented, cpu_s, wall_s, reseg_s in rows:
        print(f"| {stem} | {n} | {'yes' if segmented else 'no'} | {cpu_s:.2f} | {wall_s:.2f} | {reseg_s:.2f} |")
    print(f"\nscoring: median {statistics.median(r[3] for r in rows):.2f} s CPU (max {max(r[3] for r in rows):.2f}), "
          f"median {statistics.median(r[4] for r in rows):.2f} s wall; segmenting every scan anew: median "
          f"{statistics.median(r[5] for r in rows):.2f} s CPU (max {max(r[5] for r in rows):.2f}); "
          f"over {len(rows)} ToolWeb {'scan-like copies (' + args.scan + ')' if args.scan else 'scans'} "
          f"({', '.join(shipped_names())})")


if __name__ == "__main__":
    main()

"""Train MB+IM without some of its inputs: an ablation, in a store of its own that reads another's datasets.

MB+IM (every family) and its family folds are trained as ``affordance train
--dataset D --predictor MB+IM --folds K`` trains them, on the same rows, but
with the named inputs left out (and the offset, when it is one of them: the
nets then learn the depth itself); ``benchmarks/scans.py --simulate --store
OUT`` then judges them beside the shipped inputs' (``--store SRC``), so the
difference an input makes is measured on the same rows, tools and trials.

    PYTHONPATH=. python benchmarks/mbim_inputs.py --store /tmp/study --out-store /tmp/noblow --without blow_depth_m
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from affordance.cli.app import run_flow
from affordance_core import learning
from affordance_core.learning import OURS, PREDICTOR_SPECS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--store", type=Path, required=True, help="store whose datasets are read")
    parser.add_argument("--out-store", type=Path, required=True, help="store the ablated predictors are saved to")
    parser.add_argument("--without", required=True, help="comma-separated inputs to leave out")
    parser.add_argument("--dataset", default="broad")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--members", type=int, default=10)
    args = parser.parse_args()
    spec = PREDICTOR_SPECS[OURS]
    dropped = [name for name in args.without.split(",") if name]
    unknown = sorted(set(dropped) - set(spec.inputs))
    if unknown:
        parser.error(f"not inputs of {OURS}: {', '.join(unknown)} (its inputs: {', '.join(spec.inputs)})")
    if args.out_store.resolve() == args.store.resolve():
        parser.error("--out-store must differ from --store: the ablated predictors would shadow the real ones")
    args.out_store.mkdir(parents=True, exist_ok=True)
    for folder in ("datasets", "datasets-aside"):
        link = args.out_store / folder
        if not link.exists():
            link.symlink_to((args.store / folder).resolve(), target_is_directory=True)
    learning.PREDICTOR_SPECS[OURS] = replace(
        spec, inputs=tuple(n for n in spec.inputs if n not in dropped),
        log_inputs=tuple(n for n in spec.log_inputs if n not in dropped),
        offset=None if spec.offset and spec.offset[0] in dropped else spec.offset,
        description=f"{spec.description} (ablation: without {', '.join(dropped)})")
    from flows.train import train_predictors

    summaries = run_flow(train_predictors, args.dataset, [OURS], str(args.out_store), args.members, args.folds)
    for s in summaries:
        print(f"{s['predictor']}: {s['rows']} rows, R^2 {s['r2']:.3f}, category exact {100 * s['category_exact']:.0f}%")


if __name__ == "__main__":
    main()

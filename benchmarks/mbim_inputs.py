"""Train MB+IM another way: an ablation, in a store of its own that reads another's datasets.

MB+IM (every family) and its family folds are trained as ``affordance train
--dataset D --predictor MB+IM --folds K`` trains them, on the same rows, but
with the named inputs left out (``--without``; the offset and its stop too,
when the offset is one of them: the nets then learn the depth itself; the
stop alone, when it is: the ideal blow then runs to the box) or with the ideal blow's depth
taken as a bound (``--offset-bounds`` on or off: the nets learn only what the
shape costs it). ``benchmarks/scans.py --simulate --store OUT`` or
``affordance evaluate`` in OUT then judge them beside the shipped ones
(``--store SRC``), so the difference is measured on the same rows, tools and
trials.

    PYTHONPATH=. python benchmarks/mbim_inputs.py --store /tmp/study --out-store /tmp/noblow --without blow_depth_m
    PYTHONPATH=. python benchmarks/mbim_inputs.py --store /tmp/study --out-store /tmp/cost --offset-bounds on

Another task's MB+IM (``--task``) can leave out the inputs it reads beside the swing's
(``learning.TASK_INPUTS``: scooping's ideal scoop); ``benchmarks/task_predictor.py --store OUT`` then judges
it against its simulator, row by row, as it judges the shipped one:

    PYTHONPATH=. python benchmarks/mbim_inputs.py --task scooping_grains --dataset scooping_grains \
        --store /tmp/scoop --out-store /tmp/noscoop --without scoop_grains
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from affordance.cli.app import run_flow
from flows.configure import configure
from affordance_core import learning
from affordance_core.learning import OURS, PREDICTOR_SPECS
from affordance_core.task import DEFAULT_TASK
from storage.dataset import default_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--store", type=Path, required=True, help="store whose datasets are read")
    parser.add_argument("--out-store", type=Path, required=True, help="store the ablated predictors are saved to")
    parser.add_argument("--without", default="", help="comma-separated inputs to leave out")
    parser.add_argument("--offset-bounds", choices=("on", "off"), default=None,
                        help="take the offset's depth as a bound (the nets learn only a cost), or not")
    parser.add_argument("--task", default=DEFAULT_TASK, help="whose MB+IM (another task's: only the inputs it "
                                                              "reads beside the swing's can be left out)")
    parser.add_argument("--dataset", help="default: broad for hammering, another task's own")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--members", type=int, default=10)
    args = parser.parse_args()
    configure(quiet=True)  # as the CLI: no telemetry from an offline machine, a flow's progress lines only
    args.dataset = args.dataset or ("broad" if args.task == DEFAULT_TASK else default_dataset(args.task))
    dropped = [name for name in args.without.split(",") if name]
    if args.task == DEFAULT_TASK:
        spec, changes = hammering_ablation(parser, args, dropped)
    else:
        extra = learning.TASK_INPUTS.get(args.task, ())
        if set(dropped) - set(extra) or not dropped or args.offset_bounds is not None:
            parser.error(f"{args.task}: only --without, of the inputs its {OURS} reads beside the swing's "
                         f"({', '.join(extra) or 'none'}); got: {args.without or 'nothing'}")
        changes = f"without {', '.join(dropped)}"
    if args.out_store.resolve() == args.store.resolve():
        parser.error("--out-store must differ from --store: the ablated predictors would shadow the real ones")
    args.out_store.mkdir(parents=True, exist_ok=True)
    for folder in ("datasets", "datasets-aside"):
        link = args.out_store / folder
        if not link.exists():
            link.symlink_to((args.store / folder).resolve(), target_is_directory=True)
    if args.task == DEFAULT_TASK:
        learning.PREDICTOR_SPECS[OURS] = spec
    else:
        learning.TASK_INPUTS[args.task] = tuple(n for n in extra if n not in dropped)
    train(args, changes)


def hammering_ablation(parser, args, dropped: list[str]):
    """Hammering's ours with ``dropped`` left out and the offset's bounds as ``--offset-bounds`` says, and the
    changes in words."""
    spec = PREDICTOR_SPECS[OURS]
    unknown = sorted(set(dropped) - set(spec.inputs))
    if unknown:
        parser.error(f"not inputs of {OURS}: {', '.join(unknown)} (its inputs: {', '.join(spec.inputs)})")
    if not dropped and args.offset_bounds is None:
        parser.error("nothing to change: give --without or --offset-bounds")
    offset = None if spec.offset and spec.offset[0] in dropped else spec.offset
    if offset is None and spec.offset_stop and spec.offset_stop not in dropped:
        dropped.append(spec.offset_stop)  # the stop is read by no net: without the offset it goes too
    if offset is None and args.offset_bounds == "on":
        parser.error(f"--offset-bounds on needs the offset, and --without drops it ({spec.offset[0]})")
    bounds = spec.offset_bounds if args.offset_bounds is None else args.offset_bounds == "on"
    changes = "; ".join(([f"without {', '.join(dropped)}"] if dropped else []) +
                        ([f"offset bounds {args.offset_bounds}"] if args.offset_bounds else []))
    return replace(
        spec, inputs=tuple(n for n in spec.inputs if n not in dropped),
        log_inputs=tuple(n for n in spec.log_inputs if n not in dropped),
        offset=offset, offset_bounds=bounds and offset is not None,
        offset_stop=spec.offset_stop if offset is not None and spec.offset_stop not in dropped else None,
        description=f"{spec.description} (ablation: {changes})"), changes


def train(args, ablation: str) -> None:
    """MB+IM and its folds on the source store's rows, saved in the out-store (which links to its datasets)."""
    from flows.train import train_predictors

    print(f"{OURS} ({args.task}), ablation: {ablation}", flush=True)
    summaries = run_flow(train_predictors, args.dataset, [OURS], str(args.out_store), args.members, args.folds)
    for s in summaries:
        print(f"{s['predictor']}: {s['rows']} rows, R^2 {s['r2']:.3f}, category exact {100 * s['category_exact']:.0f}%")


if __name__ == "__main__":
    main()

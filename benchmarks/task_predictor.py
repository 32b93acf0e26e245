"""A task's MB+IM against its own simulator, held out by family: how often the fold ensemble that never saw a
tool's family gives the category the simulator gave that tool's variants.

    PYTHONPATH=. .venv/bin/python benchmarks/task_predictor.py --task lifting_pancake --store /tmp/lift \\
        --generate --out benchmarks/lifting_mbim_folds.json

With ``--generate`` it first builds the task's dataset in the store, as these commands would (the flows
in-process: every rated ToolWeb tool of the task, its measured mass, ``--n`` Sobol variants (``--method``:
over every tool's bounds, ``sobol``, or around each tool, ``local``) and itself, ``--trials`` each), and trains
MB+IM with ``--folds`` family folds on it::

    AFFORDANCE_HOME=/tmp/lift affordance generate --task lifting_pancake --method sobol --n 4 --trials 5 \\
        --masses ../shared/data/toolweb/groundtruth_lifting_pancake.csv --base ... (every rated ToolWeb tool)
    AFFORDANCE_HOME=/tmp/lift affordance train --dataset lifting_pancake --predictor MB+IM --folds 5

Every row of the task's dataset (a base tool itself or one of its Sobol variants, simulated) is predicted by
the MB+IM fold of the same training run that held its family out (``judging.choose_predictor``); built-in
bases are in every fold and are left out. Writes OUT (JSON) and OUT with ``.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from collections import defaultdict
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
TOOLWEB = Path(__file__).resolve().parents[2] / "shared" / "data" / "toolweb"

from affordance_core.io import atomic_path  # noqa: E402
from affordance_core.judging import choose_predictor  # noqa: E402
from affordance_core.evaluation import read_labels, tool_class  # noqa: E402
from affordance_core.learning import OURS  # noqa: E402
from affordance_core.task import get_task  # noqa: E402
from affordance_core.tools import BUILTIN_TOOLS  # noqa: E402
from storage.dataset import default_dataset, read_dataset  # noqa: E402
from storage.registry import fold_groups, task_model_name  # noqa: E402


def generate_and_train(task, dataset: str, args) -> None:
    """The task's dataset of every rated ToolWeb tool and its Sobol variants, then MB+IM with family folds."""
    from flows.generate import generate_dataset
    from flows.train import train_predictors

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # rows listed twice, files with re-estimated normals: the data's own
        labelled, _ = read_labels(args.toolweb / task.ratings_csv, args.toolweb)
    labelled = labelled[::max(1, len(labelled) // args.limit)][: args.limit] if args.limit else labelled
    summary = generate_dataset([str(t.path) for t in labelled], args.method, n=args.n, dataset=dataset,
                               store=args.store, n_trials=args.trials, task=task.name,
                               masses={t.path.stem.lower(): t.mass_kg for t in labelled})
    print(f"generated {summary.done} variants of {len(labelled)} tools ({summary.failed} failed), "
          f"{summary.trials_per_s:.2f} trials/s, {summary.seconds / 60:.1f} min", flush=True)
    if summary.failed:
        sys.exit(f"error: {summary.failed} variants failed; their errors are in {summary.failed_path}")
    started = time.perf_counter()
    train_predictors(dataset, [OURS], args.store, folds=args.folds)
    print(f"trained {OURS} and {args.folds} folds in {time.perf_counter() - started:.0f} s", flush=True)


def judge(task, table, group) -> dict:
    """Per family and over all held-out rows: MB+IM's category against the simulator's (the row's)."""
    rows = [r for r in table.to_pylist() if r["error"] is None and r["base"] not in BUILTIN_TOOLS]
    by_family: dict[str, list[tuple[int, int]]] = defaultdict(list)
    unseen_rows = 0
    for row in rows:
        cls = tool_class(row["base"])
        predictor, unseen = choose_predictor(group, cls)
        if not unseen:
            continue
        unseen_rows += 1
        outcome = float(predictor.predict_named([row])[0][0])
        by_family[cls].append((task.category(outcome), int(row["category"])))
    pairs = [p for family in by_family.values() for p in family]
    predicted, simulated = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    summary = {"rows": unseen_rows, "families": len(by_family),
               "exact": float(np.mean(predicted == simulated)),
               "mean_abs_category_diff": float(np.mean(np.abs(predicted - simulated))),
               "bias": float(np.mean(predicted - simulated)),
               "always_the_simulator_s_majority": float(np.mean(simulated == np.bincount(simulated).argmax())),
               "per_family": {cls: {"rows": len(p), "exact": float(np.mean([a == b for a, b in p])),
                                    "mean_abs_category_diff": float(np.mean([abs(a - b) for a, b in p])),
                                    "simulated_categories": "".join(str(b) for _, b in sorted(p, key=lambda q: q[1])),
                                    "predicted_categories": "".join(str(a) for a, _ in sorted(p, key=lambda q: q[1]))}
                              for cls, p in sorted(by_family.items())}}
    return summary


def markdown(summary: dict) -> str:
    lines = [f"# {summary['task']}: MB+IM against its simulator, held out by family", "",
             f"Command: `{summary['command']}` ({summary['date']}; dataset {summary['dataset']}, "
             f"{summary['dataset_rows']} rows, simulator version {summary['sim_version']})", "",
             "| measure | value |", "| --- | --- |",
             f"| held-out rows judged | {summary['rows']} ({summary['families']} families) |",
             f"| MB+IM category = simulator's | **{summary['exact']:.0%}** |",
             f"| mean absolute category difference | **{summary['mean_abs_category_diff']:.2f}** |",
             f"| bias (MB+IM - simulator) | {summary['bias']:+.2f} |",
             f"| always the simulator's commonest category | {summary['always_the_simulator_s_majority']:.0%} |", "",
             "| family | rows | exact | mean abs diff | simulator | MB+IM |", "| --- | --- | --- | --- | --- | --- |"]
    for cls, f in summary["per_family"].items():
        lines.append(f"| {cls} | {f['rows']} | {f['exact']:.0%} | {f['mean_abs_category_diff']:.2f} | "
                     f"{f['simulated_categories']} | {f['predicted_categories']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--store", required=True, help="the store the dataset and the fold ensembles are in")
    parser.add_argument("--dataset", help="default: the task's own (its name)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--generate", action="store_true", help="first generate the dataset and train the folds")
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--n", type=int, default=4, help="Sobol variants of each tool (with --generate)")
    parser.add_argument("--method", choices=["sobol", "local"], default="sobol",
                        help="the Sobol design: over every tool's bounds or around each tool (with --generate)")
    parser.add_argument("--trials", type=int, default=5, help="trials of each variant (with --generate)")
    parser.add_argument("--folds", type=int, default=5, help="family folds of MB+IM (with --generate)")
    parser.add_argument("--limit", type=int, help="only N of the rated tools, spread over the families (with "
                                                  "--generate; a quick look)")
    args = parser.parse_args()
    task = get_task(args.task)
    dataset = args.dataset or default_dataset(task.name)
    if args.generate:
        generate_and_train(task, dataset, args)
    table = read_dataset(dataset, args.store)
    group = fold_groups([task_model_name(OURS, task.name)], args.store)[task_model_name(OURS, task.name)]
    if len(group) < 2:
        sys.exit(f"error: {args.store}: no fold ensembles of {task_model_name(OURS, task.name)} (train --folds K)")
    summary = {"task": task.name, "dataset": dataset, "dataset_rows": table.num_rows, "sim_version": task.sim_version,
               "folds": len(group) - 1, "date": date.today().isoformat(),
               "command": "PYTHONPATH=. .venv/bin/python benchmarks/task_predictor.py " + " ".join(sys.argv[1:]),
               **judge(task, table, group)}
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(summary, indent=1) + "\n")
    with atomic_path(args.out.with_suffix(".md")) as tmp:
        tmp.write_text(markdown(summary))
    print(f"{task.name}: {summary['rows']} held-out rows; MB+IM = simulator {summary['exact']:.0%}, mean diff "
          f"{summary['mean_abs_category_diff']:.2f}")


if __name__ == "__main__":
    main()

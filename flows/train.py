"""Training and its honest variant: predictors trained from a stored dataset into the model registry.

``train_predictors`` trains each named predictor (one task each, on a
thread pool). With ``folds`` it also trains, per predictor that learns from
every base, one ensemble per fold of tool families (``evaluation.class_folds``:
a mallet folds with the hammers) with that fold's ToolWeb bases left out;
evaluation scores each tool with the fold, of the same run, that never saw its
family.
"""

from __future__ import annotations

import os
import uuid

from prefect import flow, get_run_logger
from prefect.artifacts import create_table_artifact
from prefect.task_runners import ThreadPoolTaskRunner

from affordance_core.errors import ToolInputError
from affordance_core.evaluation import class_folds
from affordance_core.learning import OURS, task_specs
from affordance_core.task import DEFAULT_TASK, get_task
from flows.configure import configure
from storage.dataset import DEFAULT_DATASET, dataset_path, dataset_task, read_dataset
from tasks.learn import save_trained, take_cost_shares, train_one

configure()  # the environment before a server starts (see flows.configure)

THESIS_PREDICTORS = ("HO", "HP+I", "HP-I")


@flow(name="train-predictors", task_runner=ThreadPoolTaskRunner(max_workers=os.cpu_count() or 1))
def train_predictors(dataset: str = DEFAULT_DATASET, predictors: list[str] | None = None, store: str | None = None,
                     members: int = 10, folds: int = 0) -> list[dict]:
    """Train ``predictors`` of the dataset's task (default: hammering's thesis three, another task's MB+IM)
    on ``dataset``; returns one summary per ensemble."""
    logger = get_run_logger()
    task_name = dataset_task(dataset, store) or DEFAULT_TASK
    specs = task_specs(task_name)
    names = list(predictors or (THESIS_PREDICTORS if task_name == DEFAULT_TASK else (OURS,)))
    unknown = [n for n in names if n not in specs]
    if unknown:
        raise ToolInputError(None, f"unknown predictors of {task_name}: {', '.join(unknown)} "
                                   f"(known: {', '.join(specs)})")
    if folds and all(specs[n].bases is not None for n in names):
        raise ToolInputError(dataset_path(dataset, store), f"--folds applies to predictors that learn from every "
                                                           f"base (MB+IM), not {', '.join(names)}")
    run_id = uuid.uuid4().hex[:12]  # ties a predictor to the fold ensembles trained with it
    bases = sorted(set(read_dataset(dataset, store).column("base").to_pylist())) if folds else []
    groups = {name: [train_one.submit(name, dataset, store, members, run_id=run_id)]
              + ([train_one.submit(name, dataset, store, members, tuple(classes), fold, run_id)
                  for fold, classes in enumerate(class_folds(bases, folds))] if specs[name].bases is None else [])
              for name in names}  # name -> its ensemble and, with folds, its fold ensembles
    summaries = []
    for name, futures in groups.items():
        group = [future.result() for future in futures]
        if len(group) > 1 and specs[name].offset is not None:  # saved once, with the share chosen
            group = take_cost_shares(group, dataset, store)
            logger.info("%s: %.2f of the nets' learnt cost taken, chosen by family folds (the folds': %s)",
                        group[0].name, group[0].cost_share, ", ".join(f"{p.cost_share:.2f}" for p in group[1:]))
        summaries += [save_trained(predictor, store) for predictor in group]
    task = get_task(task_name)
    for s in summaries:  # the nets' own test metrics, at the whole learnt cost
        logger.info("%s: %d rows, test RMSE %s, R^2 %.3f, category exact %.0f%%", s["predictor"], s["rows"],
                    task.shown(s[f"rmse_{task.unit}"], 2), s["r2"], 100 * s["category_exact"])
    create_table_artifact(summaries, key="train-" + dataset.lower().replace("_", "-").replace(".", "-"),
                          description=f"predictors of {task_name} trained on dataset {dataset}")
    return summaries

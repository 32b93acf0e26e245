"""Evaluation: every labelled tool in a folder judged for a task by its predictors, the simulator and two
baselines.

One task per tool on a thread pool; the report (``report.json``, ``report.md``
and two PNG charts) is written when all are in. Each predictor is taken from
the registry (newest stored, else shipped); where a predictor has fold
ensembles (``train --folds``), a tool is judged by the fold that held its
class out, so no tool is scored by a net that saw variants of its own class.
"""

from __future__ import annotations

import os
from datetime import datetime, timezone
from pathlib import Path

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact
from prefect.futures import as_completed
from prefect.task_runners import ThreadPoolTaskRunner

from affordance_core.assembly import NATURAL_PAIRS
from affordance_core.errors import ToolInputError
from affordance_core.evaluation import per_class, read_labels, reference_judges, report_outcome, summarise, write_report
from affordance_core.scoring import pair_choice, primary_predictor
from affordance_core.task import DEFAULT_TASK
from flows.configure import configure
from storage.registry import fold_groups, task_predictors
from tasks.evaluate import judge_tool

configure()  # the environment before a server starts (see flows.configure)


@flow(name="evaluate-predictors", task_runner=ThreadPoolTaskRunner(max_workers=os.cpu_count() or 1))
def evaluate_predictors(tools_dir: str, labels_csv: str, out_dir: str, predictors: list[str] | None = None,
                        store: str | None = None, n_trials: int = 10, limit: int | None = None,
                        n_pairs: int = NATURAL_PAIRS, task: str = DEFAULT_TASK) -> dict:
    """Judge every tool of ``labels_csv`` in ``tools_dir`` for ``task`` (by its predictors: none named, its
    default ones, ``registry.task_predictors``), held by its ``n_pairs`` most plausible pairs (each judge
    keeps its best); write the report to ``out_dir``; return it."""
    logger = get_run_logger()
    tools, unmatched = read_labels(labels_csv, tools_dir)
    tools = tools[:limit]
    names = [p.name for p in task_predictors(predictors or [], task, store)]
    groups = fold_groups(names, store)
    primary = primary_predictor(names)
    outcome = report_outcome(task)
    futures = [judge_tool.submit(tool, groups, primary, n_trials, n_pairs, task) for tool in tools]
    rows = []
    for future in as_completed(futures):
        rows.append(future.result())
        logger.info("judged %d/%d tools", len(rows), len(tools))
    judged = sorted((r for r in rows if "error" not in r), key=lambda r: r["tool"].lower())
    errors = sorted(r["error"] for r in rows if "error" in r)
    if not judged:
        raise ToolInputError(labels_csv, "no tool could be judged: " + "; ".join(errors[:3]))
    seen = {n: sum(not t["class_held_out"][n] for t in judged) for n in names}
    for name, count in seen.items():
        if count:
            logger.warning("%s judged %d of %d tools with nets that trained on ToolWeb tools of their own family "
                           "(train it with --folds for an honest figure)", name, count, len(judged))
    judges = names + list(reference_judges(task))
    report = {"task": task, "outcome": outcome, "tools_dir": str(tools_dir), "labels": str(labels_csv), "created_at":
              datetime.now(timezone.utc).isoformat(timespec="seconds"), "judges": judges, "primary": primary,
              "pairs": n_pairs, "pair_choice": pair_choice(n_pairs),
              "predictors": {n: {"models": [p.name for p in g], "dataset": g[0].meta.get("dataset"),
                                 "created_at": g[0].meta.get("created_at"),
                                 "tools_of_a_seen_family": seen[n]} for n, g in groups.items()},
              "summary": summarise(judged, judges, outcome["key"]), "per_class": per_class(judged, judges),
              "tools": judged, "errors": errors, "unmatched_label_rows": unmatched}
    paths = write_report(report, Path(out_dir))
    create_markdown_artifact(paths["md"].read_text().split("\n## Per class")[0], key="evaluation",
                             description=f"{task}: evaluation of {', '.join(names)} on {tools_dir}")
    return report

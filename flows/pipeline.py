"""The nightly pipeline: regenerate a dataset, retrain its predictors, and evaluate them when labels are given.

Each stage is its own flow (a subflow here), so the Prefect UI shows them
apart and each can also be run alone. Variants already stored are skipped,
so a night with no change in the simulator or the tools costs seconds.
"""

from __future__ import annotations

from typing import Literal

from prefect import flow

from flows.evaluate import evaluate_predictors
from flows.generate import generate_dataset
from flows.train import train_predictors
from storage.dataset import DEFAULT_DATASET


@flow(name="regenerate-train-evaluate")
def regenerate_train_evaluate(base_tools: list[str], method: Literal["sweep", "sobol", "local"] = "sweep", n: int = 256,
                              dataset: str = DEFAULT_DATASET, predictors: list[str] | None = None,
                              store: str | None = None, folds: int = 0, tools_dir: str | None = None,
                              labels_csv: str | None = None, out_dir: str | None = None,
                              masses: dict[str, float] | None = None) -> dict:
    """generate_dataset, then train_predictors on it, then (with ``tools_dir``, ``labels_csv`` and
    ``out_dir``) evaluate_predictors; returns the three stages' summaries."""
    generated = generate_dataset(base_tools, method=method, n=n, dataset=dataset, store=store, masses=masses)
    trained = train_predictors(dataset, predictors, store, folds=folds)
    result = {"generate": generated.to_dict(), "train": trained}
    if tools_dir and labels_csv and out_dir:
        report = evaluate_predictors(tools_dir, labels_csv, out_dir, predictors, store)
        result["evaluate"] = report["summary"]
    return result

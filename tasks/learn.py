"""Training tasks: one predictor ensemble per task, read from the dataset store and saved to the registry."""

from __future__ import annotations

from prefect import task
from prefect.cache_policies import NO_CACHE

from affordance_core.learning import table_task, task_specs, train_from_table
from storage.dataset import dataset_path, read_dataset
from storage.registry import fold_name, save_predictor, task_model_name


@task(cache_policy=NO_CACHE, task_run_name="train-{name}")
def train_one(name: str, dataset: str, store: str | None, members: int = 10,
              held_out_classes: tuple[str, ...] = (), fold: int | None = None, run_id: str | None = None) -> dict:
    """Train predictor ``name`` (``learning.task_specs`` of the dataset's task) on ``dataset`` and save it
    (``registry.task_model_name``); its summary."""
    where = str(dataset_path(dataset, store))
    table = read_dataset(dataset, store)
    task_name = table_task(table, where)
    predictor = train_from_table(fold_name(task_model_name(name, task_name), fold), task_specs(task_name)[name],
                                 table, dataset=dataset, where=where, members=members,
                                 held_out_classes=held_out_classes, meta={"fold": fold, "run_id": run_id})
    path = save_predictor(predictor, store)
    return {"predictor": predictor.name, "task": task_name, "path": str(path), "rows": predictor.meta["rows"],
            **predictor.metrics["test"], "members": len(predictor.nets)}

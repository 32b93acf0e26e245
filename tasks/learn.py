"""Training tasks: one predictor ensemble per task, trained from the dataset store and saved to the registry."""

from __future__ import annotations

from prefect import task
from prefect.cache_policies import NO_CACHE

from affordance_core.learning import table_task, task_specs, train_from_table, with_cost_shares
from affordance_core.predictor import Predictor
from storage.dataset import dataset_path, read_dataset
from storage.registry import fold_name, save_predictor, task_model_name


@task(cache_policy=NO_CACHE, task_run_name="train-{name}")
def train_one(name: str, dataset: str, store: str | None, members: int = 10,
              held_out_classes: tuple[str, ...] = (), fold: int | None = None, run_id: str | None = None) -> Predictor:
    """Predictor ``name`` (``learning.task_specs`` of the dataset's task, ``registry.task_model_name``)
    trained on ``dataset``, not yet saved."""
    where = str(dataset_path(dataset, store))
    table = read_dataset(dataset, store)
    task_name = table_task(table, where)
    return train_from_table(fold_name(task_model_name(name, task_name), fold), task_specs(task_name)[name], table,
                            dataset=dataset, where=where, members=members, held_out_classes=held_out_classes,
                            meta={"fold": fold, "run_id": run_id})


@task(cache_policy=NO_CACHE, task_run_name="cost-share-{group[0].name}")
def take_cost_shares(group: list[Predictor], dataset: str, store: str | None) -> list[Predictor]:
    """An ensemble and its fold ensembles with the share of the nets' learnt cost chosen by family folds on
    ``dataset`` (``learning.with_cost_shares``)."""
    return with_cost_shares(group, read_dataset(dataset, store), str(dataset_path(dataset, store)),
                            f"{len(group) - 1} family folds of dataset {dataset}")


@task(cache_policy=NO_CACHE, task_run_name="save-{predictor.name}")
def save_trained(predictor: Predictor, store: str | None) -> dict:
    """Save a trained predictor to the registry; its summary (file, rows, the nets' own test metrics)."""
    path = save_predictor(predictor, store)
    return {"predictor": predictor.name, "task": predictor.task, "path": str(path), "rows": predictor.meta["rows"],
            **predictor.metrics["test"], "members": len(predictor.nets)}

"""Training tasks: one predictor ensemble per task, read from the dataset store and saved to the registry."""

from __future__ import annotations

from prefect import task
from prefect.cache_policies import NO_CACHE

from affordance_core.learning import PREDICTOR_SPECS, train_from_table
from storage.dataset import dataset_path, read_dataset
from storage.registry import fold_name, save_predictor


@task(cache_policy=NO_CACHE, task_run_name="train-{name}")
def train_one(name: str, dataset: str, store: str | None, members: int = 10,
              held_out_classes: tuple[str, ...] = (), fold: int | None = None, run_id: str | None = None) -> dict:
    """Train predictor ``name`` (``learning.PREDICTOR_SPECS``) on ``dataset`` and save it; its summary."""
    predictor = train_from_table(fold_name(name, fold), PREDICTOR_SPECS[name], read_dataset(dataset, store),
                                 dataset=dataset, where=str(dataset_path(dataset, store)), members=members,
                                 held_out_classes=held_out_classes, meta={"fold": fold, "run_id": run_id})
    path = save_predictor(predictor, store)
    return {"predictor": predictor.name, "path": str(path), "rows": predictor.meta["rows"],
            **predictor.metrics["test"], "members": len(predictor.nets)}

"""Training tasks: one predictor ensemble per task, read from the dataset store and saved to the registry."""

from __future__ import annotations

from dataclasses import replace

from prefect import task
from prefect.cache_policies import NO_CACHE

from affordance_core.learning import choose_cost_shares, table_task, task_specs, train_from_table
from storage.dataset import dataset_path, read_dataset
from storage.registry import fold_name, read_predictor, replace_predictor, save_predictor, task_model_name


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


@task(cache_policy=NO_CACHE, task_run_name="cost-share-{registered}")
def take_cost_shares(registered: str, summaries: list[dict], dataset: str, store: str | None) -> dict:
    """Choose the share of the nets' learnt cost by family folds (``learning.choose_cost_shares``) for the
    predictor ``registered`` and, each on the others' families, for its fold ensembles (``summaries`` of one
    training run: their files); store them in place of those files, and point ``summaries`` at the new
    ones. The shares chosen."""
    paths = {s["predictor"]: s["path"] for s in summaries}
    marked = fold_name(registered, 0).removesuffix("0")  # "MB+IM@fold"
    folds = [read_predictor(paths[name]) for name in sorted(paths) if name.startswith(marked)]
    table = read_dataset(dataset, store)
    share, fold_shares, rates = choose_cost_shares(folds, table, str(dataset_path(dataset, store)))
    chosen = {"cost_share_chosen_by": f"{len(folds)} family folds of dataset {dataset}",
              "cost_share_held_out_category_exact": rates}  # the metrics are the nets' own, at the whole cost
    for predictor, value in zip([read_predictor(paths[registered]), *folds], [share, *fold_shares]):
        new = replace_predictor(paths[predictor.name], replace(predictor, cost_share=value,
                                                               meta={**predictor.meta, **chosen}), store)
        next(s for s in summaries if s["predictor"] == predictor.name)["path"] = str(new)
    return {"cost_share": share, "fold_cost_shares": fold_shares}

"""Training tasks: one predictor ensemble per task, read from the dataset store and saved to the registry."""

from __future__ import annotations

from datetime import datetime, timezone

import numpy as np
from prefect import task
from prefect.cache_policies import NO_CACHE

from affordance_core.errors import ToolInputError
from affordance_core.evaluation import fit_mass_thresholds, majority_category, tool_class
from affordance_core.learning import PREDICTOR_SPECS, PredictorSpec, table_hash, train_predictor
from affordance_core.categories import depth_category
from storage.dataset import dataset_path, read_dataset
from storage.registry import save_predictor


def training_rows(table, spec: PredictorSpec, held_out_classes: tuple[str, ...] = ()):
    """The spec's inputs, mode depths (m), masses (kg) and bases from a dataset table.

    Only the spec's bases are kept, less the held-out ones: a base is held out
    when its tool class (``evaluation.tool_class``) is in ``held_out_classes``
    (``evaluation.class_folds`` puts near-synonyms in together) and it is not
    a built-in, so a tool is never scored by a predictor that saw variants of
    its own family's ToolWeb tools.
    """
    from affordance_core.tools import BUILTIN_TOOLS

    bases = table.column("base").to_pylist()
    keep = np.array([(spec.bases is None or base in spec.bases)
                     and (base in BUILTIN_TOOLS or tool_class(base) not in held_out_classes) for base in bases])
    table = table.filter(keep) if len(bases) else table
    x = np.column_stack([table.column(name).to_numpy(zero_copy_only=False) for name in spec.inputs]) \
        if table.num_rows else np.zeros((0, len(spec.inputs)))
    y = table.column("mode_depth_m").to_numpy(zero_copy_only=False) if table.num_rows else np.zeros(0)
    mass = table.column("mass_kg").to_numpy(zero_copy_only=False) if table.num_rows else np.zeros(0)
    finite = np.isfinite(x).all(axis=1) & np.isfinite(y) & np.isfinite(mass)
    bases = np.array(table.column("base").to_pylist(), dtype=object)
    return x[finite], y[finite], mass[finite], sorted(set(bases[finite]))


def baselines(depth_m: np.ndarray, mass_kg: np.ndarray) -> dict:
    """The majority category and mass-only thresholds (kg) of the training rows, for evaluation's baselines."""
    categories = [depth_category(float(d)) for d in depth_m]
    return {"majority_category": majority_category(categories),
            "mass_thresholds_kg": fit_mass_thresholds(mass_kg, categories)}


@task(cache_policy=NO_CACHE, task_run_name="train-{name}")
def train_one(name: str, dataset: str, store: str | None, members: int = 10,
              held_out_classes: tuple[str, ...] = (), fold: int | None = None, run_id: str | None = None) -> dict:
    """Train predictor ``name`` (``learning.PREDICTOR_SPECS``) on ``dataset`` and save it; its summary."""
    spec = PREDICTOR_SPECS[name]
    table = read_dataset(dataset, store)
    x, y, mass, bases = training_rows(table, spec, held_out_classes)
    if len(x) < 20:
        raise ToolInputError(dataset_path(dataset, store), f"{len(x)} usable rows for {name} (bases "
                             f"{', '.join(spec.bases) if spec.bases else 'any'}); generate them first")
    columns = {n: x[:, i] for i, n in enumerate(spec.inputs)} | {"mode_depth_m": y}
    meta = {"dataset": dataset, "dataset_hash": table_hash(columns), "rows": int(len(x)), "bases": bases,
            "held_out_classes": list(held_out_classes), "fold": fold, "run_id": run_id,
            "description": spec.description,
            "baselines": baselines(y, mass),
            "created_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    registered = name if fold is None else f"{name}@fold{fold}"
    predictor = train_predictor(registered, spec.inputs, x, y, members=members or spec.members, meta=meta,
                                log_inputs=spec.log_inputs, hidden=spec.hidden, log_depth=spec.log_depth)
    path = save_predictor(predictor, store)
    return {"predictor": registered, "path": str(path), "rows": int(len(x)), **predictor.metrics["test"],
            "members": len(predictor.nets)}

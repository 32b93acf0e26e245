"""The model registry: trained predictors, in the store and shipped inside the package.

Layout under the store root (see ``storage.dataset.store_root``)::

    models/<predictor>/<model id>.json

A predictor of a task other than hammering is registered with its task,
``MB+IM@lifting_pancake`` (``task_model_name``); a fold ensemble with its
fold, ``MB+IM@fold3``.

A model id is a hash of the predictor's weights, metrics and metadata, less
the metadata that says when and in which run it was trained
(``VOLATILE_META``), so training the same predictor on the same rows again
stores one model: its file is rewritten with the newer time and run. Files
are written atomically. Each
file holds the predictor's input names, scaler, nets, metrics and meta
(training dataset name and hash, rows, creation time). ``load_predictor``
takes the newest stored one by creation time, else the one shipped in
``affordance_core/data/predictors`` (so scoring works on a fresh install).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import affordance_core
from affordance_core.errors import ToolInputError
from affordance_core.io import atomic_path
from affordance_core.predictor import Predictor
from affordance_core.task import DEFAULT_TASK, known_task
from storage.dataset import store_root

_FOLD_MARK = "@fold"  # MB+IM@fold3: fold 3 of a run of train --folds

SHIPPED_DIR = Path(affordance_core.__file__).resolve().parent / "data" / "predictors"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+@-]*$")


@dataclass(frozen=True)
class RegistryEntry:
    """One stored or shipped predictor: name, id, where, when, its task and its test metrics."""

    name: str
    model_id: str
    path: Path
    created_at: str
    shipped: bool
    dataset: str | None
    task: str
    test_metrics: dict

    def to_dict(self) -> dict:
        return {"name": self.name, "model_id": self.model_id, "path": str(self.path), "created_at": self.created_at,
                "shipped": self.shipped, "dataset": self.dataset, "task": self.task, "test": self.test_metrics}


def _checked(name: str) -> str:
    if not _NAME.match(name):
        raise ToolInputError(name, "not a usable predictor name (letters, digits, '_', '.', '+', '@', '-')")
    return name


def models_path(store: str | os.PathLike[str] | None = None) -> Path:
    """The registry folder in the store."""
    return store_root(store) / "models"


VOLATILE_META = ("created_at", "run_id")
"""Metadata of when and in which run a predictor was trained: not part of what it is."""


def model_id(predictor: Predictor) -> str:
    """16 hex chars over the predictor's serialised form, less ``VOLATILE_META``."""
    data = predictor.to_dict()
    data["meta"] = {k: v for k, v in data["meta"].items() if k not in VOLATILE_META}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def _write(predictor: Predictor, path: Path) -> Path:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(predictor.to_dict(), indent=1, sort_keys=True) + "\n")
    return path


def save_predictor(predictor: Predictor, store: str | os.PathLike[str] | None = None) -> Path:
    """Store a trained predictor; returns its file. The same predictor again (weights, metrics, metadata but
    its time and run) rewrites the same file."""
    return _write(predictor, models_path(store) / _checked(predictor.name) / f"{model_id(predictor)}.json")


def ship_predictor(predictor: Predictor, folder: Path = SHIPPED_DIR) -> Path:
    """Write a predictor as the package's shipped default of its name (used to refresh the shipped ones)."""
    return _write(predictor, folder / f"{_checked(predictor.name)}.json")


def read_predictor(path: str | os.PathLike[str]) -> Predictor:
    """One predictor file; an unreadable or malformed one raises ``ToolInputError`` naming it."""
    path = Path(path)
    try:
        predictor = Predictor.from_dict(json.loads(path.read_text()))
        known_task(predictor.task)
        return predictor
    except FileNotFoundError:
        raise ToolInputError(path, "no such predictor file") from None
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise ToolInputError(path, f"not a readable predictor file ({type(err).__name__}: {err})") from None


def _entry(path: Path, shipped: bool) -> RegistryEntry:
    predictor = read_predictor(path)
    return RegistryEntry(name=predictor.name, model_id=model_id(predictor), path=path,
                         created_at=str(predictor.meta.get("created_at", "")), shipped=shipped,
                         dataset=predictor.meta.get("dataset"), task=predictor.task,
                         test_metrics=dict(predictor.metrics.get("test", {})))


def list_predictors(store: str | os.PathLike[str] | None = None, *, shipped: bool = True) -> list[RegistryEntry]:
    """Every stored predictor (newest first per name), then the shipped ones."""
    stored = [_entry(path, False) for path in sorted(models_path(store).glob("*/*.json"))]
    stored.sort(key=lambda e: (e.name, e.created_at), reverse=True)
    stored.sort(key=lambda e: e.name)
    ships = [_entry(path, True) for path in sorted(SHIPPED_DIR.glob("*.json"))] if shipped else []
    return stored + ships


def shipped_names() -> list[str]:
    """Names of the predictors shipped in the package, in their canonical order."""
    from affordance_core.learning import PREDICTOR_SPECS

    present = {read_predictor(p).name for p in SHIPPED_DIR.glob("*.json")}
    return [name for name in PREDICTOR_SPECS if name in present] + sorted(present - set(PREDICTOR_SPECS))


def load_predictor(name: str, store: str | os.PathLike[str] | None = None, *,
                   shipped: bool = True) -> Predictor:
    """The newest stored predictor ``name``, else the shipped one (unless ``shipped`` is False)."""
    # only this name's folder is read, each file once: scoring loads a few predictors per call
    stored = [p for p in map(read_predictor, sorted((models_path(store) / _checked(name)).glob("*.json")))
              if p.name == name]
    if stored:
        return max(stored, key=lambda p: str(p.meta.get("created_at", "")))
    path = SHIPPED_DIR / f"{name}.json"
    if shipped and path.is_file():
        return read_predictor(path)
    known = sorted({e.name for e in list_predictors(store, shipped=shipped)})
    raise ToolInputError(name, "no such predictor" + (f" (known: {', '.join(known)})" if known else
                                                      "; train one with 'affordance train'"))


def task_model_name(name: str, task: str = DEFAULT_TASK) -> str:
    """The registry name of predictor ``name`` of ``task``: hammering's by its own name (``MB+IM``), another
    task's with the task (``MB+IM@lifting_pancake``)."""
    return name if task == DEFAULT_TASK else f"{name}@{task}"


def task_predictors(names: Sequence[str], task: str = DEFAULT_TASK,
                    store: str | os.PathLike[str] | None = None) -> list[Predictor]:
    """Predictors ``names`` of ``task`` (:func:`load_predictor`); none named: hammering's shipped ones, another
    task's ours (none ship). Another task's are named as trained (``MB+IM``) or registered (``MB+IM@TASK``);
    one of another task, or one not yet trained, is bad input saying what to do."""
    from affordance_core.learning import OURS, task_specs

    if known_task(task) == DEFAULT_TASK:
        predictors = [load_predictor(name, store) for name in (names or shipped_names())]
    else:
        predictors = [_of_task(name, task, task_specs(task), store) for name in (names or (OURS,))]
    for predictor in predictors:
        if predictor.task != task:
            raise ToolInputError(predictor.name, f"predicts {predictor.task}, not {task}")
    return predictors


def _of_task(name: str, task: str, specs: Sequence[str], store) -> Predictor:
    spec = name.removesuffix(f"@{task}")
    if spec not in specs:
        raise ToolInputError(name, f"is not a predictor of {task} (known: {', '.join(specs)})")
    try:
        return load_predictor(task_model_name(spec, task), store)
    except ToolInputError as err:
        if not err.problem.startswith("no such predictor"):
            raise
        raise ToolInputError(err.source, f"no such predictor of {task} in the store; train one: affordance "
                                         f"generate --task {task} --base TOOL, then affordance train "
                                         f"--dataset {task}") from None


def fold_name(name: str, fold: int | None) -> str:
    """The registry name of predictor ``name``'s fold ensemble ``fold`` (``train --folds``); ``name`` for None."""
    return name if fold is None else f"{name}{_FOLD_MARK}{fold}"


def fold_groups(names: Sequence[str], store: str | os.PathLike[str] | None = None) -> dict[str, list[Predictor]]:
    """Per name: its predictor (:func:`load_predictor`), then, by fold, the fold ensembles stored from the
    same training run (``meta.run_id``)."""
    groups = {}
    entries = list_predictors(store, shipped=False)
    for name in names:
        predictor = load_predictor(name, store)
        run = predictor.meta.get("run_id")
        folds = {}
        for entry in entries:
            if run and entry.name.startswith(f"{name}{_FOLD_MARK}") and entry.name not in folds:
                fold = read_predictor(entry.path)
                if fold.meta.get("run_id") == run:
                    folds[entry.name] = fold
        groups[name] = [predictor] + [folds[k] for k in sorted(folds)]
    return groups

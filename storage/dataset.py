"""The simulated-variant dataset: a Parquet store any Parquet reader opens as it is.

Layout under the store root (``--store DIR``, else ``$AFFORDANCE_HOME``, else
``~/.affordance``)::

    datasets/<dataset>/<base tool>/<16 hex>.parquet         the dataset: what counts, nothing else
    datasets-aside/<dataset>/failed/<base tool>/<16 hex>.parquet      failures of the current versions
    datasets-aside/<dataset>/resolved/<base tool>/<16 hex>.parquet    failures whose variants later succeeded
    datasets-aside/<dataset>/versions/<base tool>/<base key>/{rows,failed}/<16 hex>.parquet
    datasets-aside/<dataset>/legacy/base=<base tool>/...    files of the layout before 2026-12-17
    datasets-aside/<dataset>/locks/                         the writers' locks

The dataset folder holds exactly one row per variant of each base tool's
current version, each with results, so ``pandas.read_parquet(folder)``,
``pyarrow.dataset`` or DuckDB (``'<folder>/*/*.parquet'``) give the rows
``read_dataset`` gives. Everything else is kept beside it, where a plain
reader does not look: failed variants (their design and ``error``; a rerun
tries them again, and a later success makes them no longer count) and the
rows of earlier versions of a base tool (``base_key``: its file, labels,
mass or the simulator changed), which come back if that version is
generated again.

Every write holds the dataset's write lock (``fcntl.flock``, released by the
kernel when a process dies, so a kill leaves no stale lock), rows of a variant
already stored are dropped rather than written twice, and each file is written
atomically (a temporary file renamed into place), named by a hash of its ids.
``claim_bases`` lets one generate run at a time work on a base tool of a
dataset, so concurrent runs never redo each other's work. Reads check every
file's schema and folder and raise ``ToolInputError`` naming the file;
nothing is skipped silently. A dataset of the old layout (``base=<tool>``
folders, failures and old versions mixed in) reads as before and is rewritten
in the new layout by the next write or ``upgrade_layout`` (the old files are
moved to ``legacy/``, never deleted).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import re
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

import affordance_core
from affordance_core.errors import ToolInputError
from affordance_core.io import atomic_path
from affordance_core.model import COM_NAMES, INERTIA_NAMES, VECTOR_NAMES
from affordance_core.task import DEFAULT_TASK, TASK_MODULES
from storage._parquet import read_table, schema_mismatch

DEFAULT_HOME = Path("~/.affordance")
"""The store root when neither ``--store`` nor ``AFFORDANCE_HOME`` is given."""
DEFAULT_DATASET = "default"
LEGACY_BASE_KEY = ""
"""The base key of rows from files written before rows carried one: stale once their base is generated again."""
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
SHIPPED_DATASETS_DIR = Path(affordance_core.__file__).resolve().parent / "data" / "datasets"
"""Datasets shipped in the package: the rows the shipped predictors learnt from."""
CLAIM_POLL_S = 0.2
"""How often a run waiting for another run's claim on a base tool looks again."""

DATASET_SCHEMA = pa.schema(
    [pa.field("variant_id", pa.string(), nullable=False),
     pa.field("base", pa.string(), nullable=False),
     pa.field("base_key", pa.string(), nullable=False),         # the base's geometry, density, task, sim version
     pa.field("task", pa.string(), nullable=False),             # affordance_core.task: one task per dataset
     pa.field("method", pa.string(), nullable=False),           # sweep | sobol | local
     pa.field("parameter", pa.string()),                         # the entry a sweep changed; null: base, Sobol
     pa.field("method_params", pa.string(), nullable=False),    # JSON: {"steps": 18} or {"n": 256, "seed": 0}
     pa.field("requested_vector", pa.list_(pa.float64(), len(VECTOR_NAMES)), nullable=False)]  # m, rad
    + [pa.field(name, pa.float64()) for name in VECTOR_NAMES]   # the realised vector, m and rad
    + [pa.field(name, pa.float64()) for name in INERTIA_NAMES]  # principal moments about the COM, ascending
    + [pa.field("mass_kg", pa.float64()), pa.field("density_kg_m3", pa.float64())]
    + [pa.field(name, pa.float64()) for name in COM_NAMES]
    + [pa.field("x_offset_m", pa.float64()),
       pa.field("blow_depth_m", pa.float64()),                  # affordance_core.strike.ideal_blow's depth
       pa.field("box_clearance_m", pa.float64()),               # affordance_core.strike.box_clearance_m
       pa.field("scoop_grains", pa.float64()),                  # affordance_core.scoop.ideal_scoop_grains
       pa.field("trial_outcomes", pa.list_(pa.float64())),     # in the task's unit (hammering: depth, m)
       pa.field("trial_statuses", pa.list_(pa.string())),      # affordance_core.trials.TRIAL_STATUSES
       pa.field("outcome", pa.float64()),                        # the trials' score: Task.aggregate
       pa.field("category", pa.int8()),                          # 1..4
       pa.field("sim_version", pa.string(), nullable=False),
       pa.field("mjcf_sha256", pa.string()),
       pa.field("wall_time_s", pa.float64(), nullable=False),
       pa.field("created_at", pa.timestamp("us", tz="UTC"), nullable=False),
       pa.field("error", pa.string())]                           # null on success; else the failure, results null
)
"""One row per variant. A failed variant keeps its id, design and error; its results are null. Outcomes are in
the task's unit (``Task.unit``): a nail's depth in m, the share of a pancake lifted, grains held."""
LEGACY_COLUMNS = {"trial_depths_m": "trial_outcomes", "mode_depth_m": "outcome", "mode_outcome": "outcome"}
"""Columns of files written before datasets had a task (all hammering's), or before a task's score could be
the trials' mean (``mode_outcome``), by their names now."""


@dataclass(frozen=True)
class DatasetInfo:
    """Counts of a stored dataset: its task, rows per base tool, failures, category histogram, files, and
    where the failures are kept."""

    path: Path
    task: str | None
    rows_by_base: dict[str, int]
    failed_by_base: dict[str, int]
    categories: dict[int, int]
    files: int
    failed_path: Path

    def to_dict(self) -> dict:
        return {"path": str(self.path), "task": self.task, "files": self.files, "rows": sum(self.rows_by_base.values()),
                "rows_by_base": self.rows_by_base, "failed_by_base": self.failed_by_base,
                "failed_path": str(self.failed_path), "categories": {str(k): v for k, v in self.categories.items()}}


def store_root(store: str | os.PathLike[str] | None = None) -> Path:
    """``store``, else ``$AFFORDANCE_HOME``, else ``~/.affordance``."""
    chosen = store if store is not None else os.environ.get("AFFORDANCE_HOME") or DEFAULT_HOME
    return Path(chosen).expanduser()


def _checked_name(name: str, what: str) -> str:
    if not _NAME.match(name):
        raise ToolInputError(name, f"not a usable {what} name (letters, digits, '_', '.', '-')")
    return name


def default_dataset(task: str = DEFAULT_TASK) -> str:
    """The dataset a task's rows go to when none is named: ``default`` for hammering, else the task's name."""
    return DEFAULT_DATASET if task == DEFAULT_TASK else _checked_name(task, "dataset")


def shipped_dataset(name: str = DEFAULT_DATASET) -> pa.Table:
    """The rows of dataset ``name`` shipped in the package (``ship_dataset``): what its shipped predictors
    learnt from, sorted by base and id; an unshipped name raises ``ToolInputError``."""
    path = SHIPPED_DATASETS_DIR / f"{_checked_name(name, 'dataset')}.parquet"
    if not path.is_file():
        raise ToolInputError(path, "no such shipped dataset")
    return _schema_checked(path)


def ship_dataset(name: str, store: str | os.PathLike[str] | None = None, folder: Path | None = None) -> Path:
    """Write dataset ``name``'s rows (``read_dataset``) as one Parquet file in the package, beside the
    predictors trained on it (``scripts/ship_predictors.py --dataset``); returns the file."""
    path = (folder or SHIPPED_DATASETS_DIR) / f"{_checked_name(name, 'dataset')}.parquet"
    table = read_dataset(name, store)
    if not table.num_rows:
        raise ToolInputError(dataset_path(name, store), "no rows to ship")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def dataset_path(name: str, store: str | os.PathLike[str] | None = None) -> Path:
    """The folder of dataset ``name`` in the store: its current rows and nothing else."""
    return store_root(store) / "datasets" / _checked_name(name, "dataset")


def aside_path(name: str, store: str | os.PathLike[str] | None = None) -> Path:
    """The folder beside the dataset for its failed rows, earlier base versions, old-layout files and locks."""
    return store_root(store) / "datasets-aside" / _checked_name(name, "dataset")


def failed_path(name: str, store: str | os.PathLike[str] | None = None) -> Path:
    """Where the failed variants of the current base versions are kept (their rows carry the ``error``)."""
    return aside_path(name, store) / "failed"


def _versions_path(name: str, store, base: str, key: str) -> Path:
    return aside_path(name, store) / "versions" / base / (key or "legacy")


# --- locks -------------------------------------------------------------------------------------------------

def _lock_file(name: str, store, lock: str) -> Path:
    return aside_path(name, store) / "locks" / f"{lock}.lock"


@contextmanager
def _flock(path: Path, mode: int, open_mode: str = "a") -> Iterator[None]:
    with open(path, open_mode) as handle:
        fcntl.flock(handle, mode)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextmanager
def _write_lock(name: str, store) -> Iterator[None]:
    path = _lock_file(name, store, "write")
    path.parent.mkdir(parents=True, exist_ok=True)
    with _flock(path, fcntl.LOCK_EX):
        yield


@contextmanager
def _read_lock(name: str, store) -> Iterator[None]:
    """Shared with other readers, apart from a write in progress; none where no writer ever made the lock
    (a read creates nothing) or it cannot be opened (a read-only store)."""
    with ExitStack() as stack:
        try:
            stack.enter_context(_flock(_lock_file(name, store, "write"), fcntl.LOCK_SH, "r"))
        except OSError:
            pass
        yield


@contextmanager
def claim_bases(name: str, bases: Sequence[str], store: str | os.PathLike[str] | None = None,
                on_wait: Callable[[str], None] | None = None) -> Iterator[None]:
    """Hold the dataset's claim on each base tool for a run: a second run on a claimed base waits (calling
    ``on_wait(base)`` once) until the first ends, then finds its rows stored. Claims are taken in sorted
    order (no deadlock) and released when the block ends or the process dies."""
    with ExitStack() as stack:
        for base in sorted(set(bases)):
            path = _lock_file(name, store, f"claim-{_checked_name(base, 'base tool')}")
            path.parent.mkdir(parents=True, exist_ok=True)
            handle = stack.enter_context(open(path, "a"))
            told = False
            while True:
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if not told and on_wait is not None:
                        on_wait(base)
                    told = True
                    time.sleep(CLAIM_POLL_S)  # polled, so Ctrl-C lands at once
        yield


# --- files -------------------------------------------------------------------------------------------------

def _digest(ids: Sequence[str]) -> str:
    return hashlib.sha256("\n".join(sorted(ids)).encode()).hexdigest()[:16]


def _parquet_files(folder: Path) -> list[Path]:
    """A folder's Parquet files (temporary files of interrupted writes, dot-prefixed, aside), sorted."""
    return sorted(p for p in folder.glob("*.parquet") if not p.name.startswith(".")) if folder.is_dir() else []


def dataset_files(name: str, store: str | os.PathLike[str] | None = None) -> list[Path]:
    """The dataset's files (each base tool's folder; old-layout ``base=`` folders too), sorted."""
    root = dataset_path(name, store)
    if not root.is_dir():
        return []
    return [f for folder in sorted(p for p in root.iterdir() if p.is_dir()) for f in _parquet_files(folder)]


def _legacy_files(name: str, store) -> list[Path]:
    root = dataset_path(name, store)
    return [f for f in dataset_files(name, store) if f.parent.name.startswith("base=") and f.parent.parent == root]


def _current_files(name: str, store) -> list[Path]:
    return [f for f in dataset_files(name, store) if not f.parent.name.startswith("base=")]


def _failed_files(name: str, store) -> list[Path]:
    root = failed_path(name, store)
    if not root.is_dir():
        return []
    return [f for folder in sorted(p for p in root.iterdir() if p.is_dir()) for f in _parquet_files(folder)]


def _legacy_upgraded(table: pa.Table) -> pa.Table:
    """A table of an older schema in the current one: no ``base_key``, the legacy key; no ``task``,
    hammering's (its depth columns renamed); ``mode_outcome`` renamed ``outcome``; no ``blow_depth_m``,
    ``box_clearance_m`` or ``scoop_grains``, null (the base keys of the task that reads them name the columns
    since, so such rows are of an older base version there)."""
    names = table.schema.names
    if "base_key" not in names and "base" in names:
        column = pa.array([LEGACY_BASE_KEY] * table.num_rows, pa.string())
        table = table.add_column(names.index("base") + 1, DATASET_SCHEMA.field("base_key"), column)
    names = table.schema.names
    if not set(names).isdisjoint(LEGACY_COLUMNS):
        table = table.rename_columns([LEGACY_COLUMNS.get(n, n) for n in names])
    names = table.schema.names
    if "task" not in names and "base_key" in names:
        column = pa.array([DEFAULT_TASK] * table.num_rows, pa.string())
        table = table.add_column(names.index("base_key") + 1, DATASET_SCHEMA.field("task"), column)
    for after, added in (("x_offset_m", "blow_depth_m"), ("blow_depth_m", "box_clearance_m"),
                         ("box_clearance_m", "scoop_grains")):
        names = table.schema.names
        if added not in names and after in names:
            table = table.add_column(names.index(after) + 1, DATASET_SCHEMA.field(added),
                                     pa.nulls(table.num_rows, pa.float64()))
    return table


def _schema_checked(path: Path) -> pa.Table:
    """One file in the dataset schema (an older schema's upgraded, ``_legacy_upgraded``); another schema is
    bad input naming it."""
    table = _legacy_upgraded(read_table(path))
    detail = schema_mismatch(table, DATASET_SCHEMA)
    if detail:
        raise ToolInputError(path, f"does not match the dataset schema ({detail})")
    return table.cast(DATASET_SCHEMA)


def _read_file(path: Path, base: str | None = None) -> pa.Table:
    """One checked file (:func:`_schema_checked`) holding only rows of the base tool its folder names."""
    table = _schema_checked(path)
    base = base if base is not None else path.parent.name.removeprefix("base=")
    if table.num_rows and set(table.column("base").to_pylist()) != {base}:
        raise ToolInputError(path, f"holds rows of another base tool than its folder '{base}'")
    return table


def _concat(tables: list[pa.Table]) -> pa.Table:
    return pa.concat_tables(tables) if tables else DATASET_SCHEMA.empty_table()


def _one_per_id(table: pa.Table) -> pa.Table:
    """One row per id: a success over a failure, then the newest."""
    if not table.num_rows:
        return table
    order = table.append_column("_failed", pc.is_valid(table.column("error"))).sort_by(
        [("variant_id", "ascending"), ("_failed", "ascending"), ("created_at", "descending")])
    ids = order.column("variant_id").to_pylist()
    first = [i for i, vid in enumerate(ids) if i == 0 or vid != ids[i - 1]]
    return order.take(first).drop_columns(["_failed"])


def _sorted(table: pa.Table) -> pa.Table:
    return table.sort_by([("base", "ascending"), ("variant_id", "ascending")])


def _read_legacy(files: list[Path]) -> pa.Table:
    """Rows of the old layout as they counted: of each base, its newest row's version; one row per id."""
    table = _concat([_read_file(path) for path in files])
    if table.num_rows:
        current = base_keys_of(table)
        table = table.filter(pa.array([current[base] == key for base, key in zip(
            table.column("base").to_pylist(), table.column("base_key").to_pylist())]))
    return _one_per_id(table)


def read_dataset(name: str, store: str | os.PathLike[str] | None = None, *,
                 include_failed: bool = False) -> pa.Table:
    """The dataset as one table, one row per variant id, sorted by base and id (empty if none): exactly
    the rows of the dataset folder.

    With ``include_failed``, also the failed variants of the current base versions that have no success
    (their newest failure), from beside the dataset.
    """
    with _read_lock(name, store):
        legacy = _legacy_files(name, store)
        current = _concat([_read_file(path) for path in _current_files(name, store)])
        failed = _concat([_read_file(path) for path in _failed_files(name, store)]) if include_failed else None
    if legacy:  # not yet rewritten in the new layout: read as it counted
        table = _one_per_id(_concat([_read_legacy(legacy).cast(DATASET_SCHEMA), current]))
        if not include_failed:
            table = table.filter(pc.is_null(table.column("error")))
        return _sorted(table)
    if include_failed and failed.num_rows:
        done = current.column("variant_id").combine_chunks() if current.num_rows else pa.array([], pa.string())
        failed = _one_per_id(failed.filter(pc.invert(pc.is_in(failed.column("variant_id"), value_set=done))))
        current = _concat([current, failed])
    return _sorted(current)


def dataset_task(name: str, store: str | os.PathLike[str] | None = None) -> str | None:
    """The task whose rows dataset ``name`` holds (each dataset holds one), else None: no rows yet."""
    with _read_lock(name, store):
        return _dataset_task_locked(name, store)


def _dataset_task_locked(name: str, store) -> str | None:
    folders = [dataset_path(name, store), aside_path(name, store)]
    for path in sorted(p for folder in folders if folder.is_dir() for p in folder.rglob("*.parquet")
                       if not p.name.startswith(".")):
        tasks = _schema_checked(path).column("task")
        if len(tasks):
            return tasks[0].as_py()
    return None


def require_task(name: str, task: str, store: str | os.PathLike[str] | None = None, *, locked: bool = False) -> None:
    """Refuse (``ToolInputError`` naming the dataset) to put ``task``'s rows in a dataset of another task's
    (``locked``: the caller holds the write lock)."""
    held = _dataset_task_locked(name, store) if locked else dataset_task(name, store)
    if held not in (None, task):
        raise ToolInputError(dataset_path(name, store), f"holds rows of task {held}, not {task}: a dataset holds "
                                                        f"one task's rows (name another dataset)")


def require_trials(table: pa.Table, n_trials: int, where: str | os.PathLike[str]) -> None:
    """Refuse (``ToolInputError`` naming ``where``) to add rows of ``n_trials`` trials to a dataset (its rows:
    ``table``) whose rows have another count: a stored variant is not simulated again, so the scores would mix
    counts."""
    done = table.filter(pc.is_null(table.column("error")))
    counts = sorted(set(pc.list_value_length(done.column("trial_outcomes")).to_pylist())) if done.num_rows else []
    if counts and counts != [n_trials]:
        raise ToolInputError(where, f"holds rows of {', '.join(map(str, counts))} trials, not {n_trials}: a "
                                    f"dataset's scores are of one trial count (name another dataset)")


def base_keys_of(table: pa.Table) -> dict[str, str]:
    """Base tool -> the base key of its newest row in a table of dataset rows."""
    newest = table.sort_by([("created_at", "descending")])
    keys: dict[str, str] = {}
    for base, key in zip(newest.column("base").to_pylist(), newest.column("base_key").to_pylist()):
        keys.setdefault(base, key)
    return keys


def stored_variants_of(table: pa.Table) -> dict[str, str]:
    """Of a table from :func:`read_dataset`, the variants stored with results, id -> base key (failures
    are not: a rerun tries them again)."""
    done = table.filter(pc.is_null(table.column("error")))
    return dict(zip(done.column("variant_id").to_pylist(), done.column("base_key").to_pylist()))


def base_keys(name: str, store: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """Base tool -> the key of the version of it whose rows the dataset holds (failures included)."""
    return base_keys_of(read_dataset(name, store, include_failed=True))


def stored_variants(name: str, store: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """The variants stored with results, id -> base key (see :func:`stored_variants_of`)."""
    return stored_variants_of(read_dataset(name, store))


def version_ids(name: str, base: str, key: str, store: str | os.PathLike[str] | None = None) -> set[str]:
    """Ids of ``base``'s variants stored with results for version ``key`` but set aside (another version is
    current); a write of that version brings them back."""
    rows = _versions_path(name, store, base, key) / "rows"
    return {vid for path in _parquet_files(rows) for vid in _read_file(path, base).column("variant_id").to_pylist()}


def set_aside_rows(name: str, base: str, store: str | os.PathLike[str] | None = None) -> pa.Table:
    """``base``'s rows with results of every version set aside (not the one the dataset holds), one per
    variant id, the newest: what ``rows.carried_row`` may bring up to the current version."""
    with _read_lock(name, store):
        folder = aside_path(name, store) / "versions" / base
        files = [path for version in sorted(folder.iterdir()) for path in _parquet_files(version / "rows")] \
            if folder.is_dir() else []
        return _one_per_id(_concat([_read_file(path, base) for path in files]))


# --- writes ------------------------------------------------------------------------------------------------

def _move_files(source: Path, target: Path) -> None:
    """Move a folder's Parquet files into another (each rename atomic), then drop the empty folder."""
    for path in _parquet_files(source):
        target.mkdir(parents=True, exist_ok=True)
        os.replace(path, target / path.name)
    if source.is_dir() and not any(source.iterdir()):
        source.rmdir()


def _current_key(name: str, store, base: str) -> str | None:
    """The version of ``base`` the dataset holds (rows or failures), else None."""
    for path in _parquet_files(dataset_path(name, store) / base) + _parquet_files(failed_path(name, store) / base):
        keys = _read_file(path, base).column("base_key").to_pylist()
        if keys:
            return keys[0]
    return None


def _switch_version(name: str, store, base: str, old: str, new: str) -> None:
    """Set ``base``'s rows and failures of version ``old`` aside, and bring back those of ``new`` if any."""
    kept = _versions_path(name, store, base, old)
    _move_files(dataset_path(name, store) / base, kept / "rows")
    _move_files(failed_path(name, store) / base, kept / "failed")
    back = _versions_path(name, store, base, new)
    _move_files(back / "rows", dataset_path(name, store) / base)
    _move_files(back / "failed", failed_path(name, store) / base)
    if back.is_dir() and not any(back.iterdir()):
        back.rmdir()


def _use_version_locked(name: str, store, base: str, key: str) -> None:
    current = _current_key(name, store, base)
    if current != key:
        # a version never held before brings nothing back; one set aside earlier comes back whole
        _switch_version(name, store, base, key if current is None else current, key)


def use_version(name: str, base: str, key: str, store: str | os.PathLike[str] | None = None) -> bool:
    """Make version ``key`` of ``base`` the one the dataset holds: the rows and failures of another version
    are set aside, this version's own come back if they were set aside before. Whether it changed."""
    with _write_lock(name, store):
        _upgrade_locked(name, store)
        changed = _current_key(name, store, base) not in (None, key)
        _use_version_locked(name, store, base, key)
    return changed


def _write_file(table: pa.Table, folder: Path) -> Path:
    path = folder / f"{_digest(table.column('variant_id').to_pylist())}.parquet"
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def _write_base(part: pa.Table, name: str, store, base: str) -> list[Path]:
    """Write one base tool's rows of one version (under the write lock): successes into the dataset, less
    ids it already holds; failures beside it."""
    _use_version_locked(name, store, base, part.column("base_key")[0].as_py())
    folder = dataset_path(name, store) / base
    held = [vid for path in _parquet_files(folder) for vid in _read_file(path, base).column("variant_id").to_pylist()]
    new = pc.invert(pc.is_in(part.column("variant_id"), value_set=pa.array(held, pa.string())))
    part = part.filter(new)
    failed = pc.is_valid(part.column("error"))
    written = []
    ok, bad = part.filter(pc.invert(failed)), part.filter(failed)
    if ok.num_rows:
        written.append(_write_file(ok, folder))
        _set_aside_resolved(name, store, base, set(held) | set(ok.column("variant_id").to_pylist()))
    if bad.num_rows:
        written.append(_write_file(bad, failed_path(name, store) / base))
    return written


def _set_aside_resolved(name: str, store, base: str, done: set[str]) -> None:
    """Move failure files whose every variant has since succeeded out of ``failed/``, into ``resolved/``."""
    for path in _parquet_files(failed_path(name, store) / base):
        if set(_read_file(path, base).column("variant_id").to_pylist()) <= done:
            target = aside_path(name, store) / "resolved" / base
            target.mkdir(parents=True, exist_ok=True)
            os.replace(path, target / path.name)


def _checked_rows(rows: Sequence[dict]) -> pa.Table:
    # A row from Prefect's result cache may be of an older schema's names (``mode_outcome``): the same values.
    rows = [{LEGACY_COLUMNS.get(k, k): v for k, v in r.items()} for r in rows]
    ids = [r["variant_id"] for r in rows]
    if len(set(ids)) != len(ids):
        raise ValueError("variant ids in a batch must be unique")
    try:
        table = pa.Table.from_pylist(list(rows), schema=DATASET_SCHEMA)
    except (pa.ArrowInvalid, pa.ArrowTypeError, KeyError) as err:
        raise ValueError(f"rows do not fit the dataset schema: {err}") from None
    extra = set().union(*(r.keys() for r in rows)) - set(DATASET_SCHEMA.names)
    if extra:
        raise ValueError(f"rows carry columns outside the dataset schema: {', '.join(sorted(extra))}")
    for base in set(table.column("base").to_pylist()):
        _checked_name(base, "base tool")
        keys = set(table.filter(pc.equal(table.column("base"), base)).column("base_key").to_pylist())
        if len(keys) > 1:
            raise ValueError(f"a batch holds rows of one version of each base tool, {base} has {len(keys)}")
    tasks = set(table.column("task").to_pylist())
    if len(tasks) > 1:
        raise ValueError("a batch holds rows of one task")
    if tasks - set(TASK_MODULES):
        raise ValueError(f"rows of an unknown task: {', '.join(sorted(tasks - set(TASK_MODULES)))}")
    return table


def write_batch(rows: Sequence[dict], name: str, store: str | os.PathLike[str] | None = None) -> list[Path]:
    """Write result rows (one version of each base tool, one task: the dataset's) under the dataset's write
    lock; returns the files written.

    Rows are checked against ``DATASET_SCHEMA`` before anything is written. Successes go into the dataset
    folder, one file per base tool, less variants it already holds; failures beside it. A row of a new
    version of a base tool sets the old version's rows aside first.
    """
    if not rows:
        return []
    table = _checked_rows(rows)
    task = table.column("task")[0].as_py()
    dataset_path(name, store).mkdir(parents=True, exist_ok=True)
    written = []
    with _write_lock(name, store):
        require_task(name, task, store, locked=True)
        _upgrade_locked(name, store)
        for base in sorted(set(table.column("base").to_pylist())):
            written += _write_base(table.filter(pc.equal(table.column("base"), base)), name, store, base)
    return written


def _old_schema_files(name: str, store) -> list[Path]:
    """Files of the current layout (rows, failures, versions set aside) written before rows carried a task or
    the box clearance, or with a column of an older name (``LEGACY_COLUMNS``); the old layout's and ``legacy/``
    are not among them."""
    found = []
    for folder in (dataset_path(name, store), aside_path(name, store)):
        for path in sorted(folder.rglob("*.parquet")) if folder.is_dir() else []:
            top = path.relative_to(folder).parts[0]
            if path.name.startswith(".") or top == "legacy" or top.startswith("base="):
                continue
            try:
                names = pq.read_schema(path).names
            except (pa.ArrowInvalid, OSError) as err:
                raise ToolInputError(path, f"not a readable Parquet file ({err})") from None
            if "task" not in names or "box_clearance_m" not in names or not set(names).isdisjoint(LEGACY_COLUMNS):
                found.append(path)
    return found


def _upgrade_locked(name: str, store) -> bool:
    """Rewrite an old-layout dataset (``base=`` folders) in the new one, the old files moved to ``legacy/``,
    and files of an older schema in the current one, in place (rows from before tasks are hammering's; old
    column names renamed: the same values; no ideal blow or clearance, null), so plain readers see one schema.
    Whether anything was rewritten."""
    old_schema = _old_schema_files(name, store)
    for path in old_schema:
        table = _schema_checked(path)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
    legacy = _legacy_files(name, store)
    if not legacy:
        return bool(old_schema)
    table = _concat([_read_file(path) for path in legacy])
    current = base_keys_of(table)
    for base in sorted(current):
        of_base = table.filter(pc.equal(table.column("base"), base))
        for key in sorted(set(of_base.column("base_key").to_pylist())):
            rows = _one_per_id(of_base.filter(pc.equal(of_base.column("base_key"), key)))
            failed = pc.is_valid(rows.column("error"))
            ok, bad = rows.filter(pc.invert(failed)), rows.filter(failed)
            if key == current[base]:
                targets = dataset_path(name, store) / base, failed_path(name, store) / base
            else:
                kept = _versions_path(name, store, base, key)
                targets = kept / "rows", kept / "failed"
            for part, folder in zip((ok, bad), targets):
                if part.num_rows:
                    _write_file(part, folder)
    for folder in sorted({path.parent for path in legacy}):
        _move_files(folder, aside_path(name, store) / "legacy" / folder.name)
    return True


def upgrade_layout(name: str, store: str | os.PathLike[str] | None = None) -> bool:
    """Rewrite dataset ``name`` in the current layout and schema if it is of an old one; whether it was."""
    if not _legacy_files(name, store) and not _old_schema_files(name, store):
        return False
    with _write_lock(name, store):
        return _upgrade_locked(name, store)


def dataset_info(name: str, store: str | os.PathLike[str] | None = None) -> DatasetInfo:
    """Row counts per base tool, failures per base tool and the category histogram."""
    path = dataset_path(name, store)
    if not path.is_dir():
        raise ToolInputError(path, "no such dataset")
    table = read_dataset(name, store, include_failed=True)
    failed = pc.is_valid(table.column("error")).to_pylist()
    rows, fails, categories = {}, {}, {}
    for base, bad, category in zip(table.column("base").to_pylist(), failed, table.column("category").to_pylist()):
        target = fails if bad else rows
        target[base] = target.get(base, 0) + 1
        if not bad:
            categories[category] = categories.get(category, 0) + 1
    return DatasetInfo(path=path, task=dataset_task(name, store), rows_by_base=rows, failed_by_base=fails,
                       categories=dict(sorted(categories.items())), files=len(dataset_files(name, store)),
                       failed_path=failed_path(name, store))

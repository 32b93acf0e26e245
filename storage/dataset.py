"""The simulated-variant dataset: a Parquet store partitioned by dataset name and base tool.

Layout under the store root (``--store DIR``, else ``$AFFORDANCE_HOME``, else
``~/.affordance``)::

    datasets/<dataset>/base=<base tool>/batch-<16 hex>.parquet

One row per variant, keyed by ``variant_id`` (see ``DATASET_SCHEMA`` for the
columns and units). Each batch file is written atomically (a temporary file
renamed into place) and named by a hash of its variant ids, so a crash never
leaves a half file and rewriting a batch replaces it. Reads check every
file's schema and partition and raise ``ToolInputError`` naming the file;
nothing is skipped silently. Of each base tool, only the rows made from the
version of its newest row count (``base_key``: a base whose file, labels,
mass or simulator changed is a new version, whose rows replace the old
ones; files written before rows carried the key read as ``LEGACY_BASE_KEY``).
A variant stored twice reads back once: a success over a failure (a failed
try, then a success), then the newest.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from affordance_core.errors import ToolInputError
from affordance_core.io import atomic_path
from affordance_core.model import COM_NAMES, INERTIA_NAMES, VECTOR_NAMES
from storage._parquet import read_table, schema_mismatch

DEFAULT_HOME = Path("~/.affordance")
"""The store root when neither ``--store`` nor ``AFFORDANCE_HOME`` is given."""
DEFAULT_DATASET = "default"
LEGACY_BASE_KEY = ""
"""The base key of rows from files written before rows carried one: stale once their base is generated again."""
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

DATASET_SCHEMA = pa.schema(
    [pa.field("variant_id", pa.string(), nullable=False),
     pa.field("base", pa.string(), nullable=False),
     pa.field("base_key", pa.string(), nullable=False),         # the base's geometry, density, sim version
     pa.field("method", pa.string(), nullable=False),           # sweep | sobol
     pa.field("parameter", pa.string()),                         # the entry a sweep changed; null: base, Sobol
     pa.field("method_params", pa.string(), nullable=False),    # JSON: {"steps": 18} or {"n": 256, "seed": 0}
     pa.field("requested_vector", pa.list_(pa.float64(), len(VECTOR_NAMES)), nullable=False)]  # m, rad
    + [pa.field(name, pa.float64()) for name in VECTOR_NAMES]   # the realised vector, m and rad
    + [pa.field(name, pa.float64()) for name in INERTIA_NAMES]  # principal moments about the COM, ascending
    + [pa.field("mass_kg", pa.float64()), pa.field("density_kg_m3", pa.float64())]
    + [pa.field(name, pa.float64()) for name in COM_NAMES]
    + [pa.field("x_offset_m", pa.float64()),
       pa.field("trial_depths_m", pa.list_(pa.float64())),
       pa.field("trial_statuses", pa.list_(pa.string())),      # affordance_core.sim.TRIAL_STATUSES
       pa.field("mode_depth_m", pa.float64()),
       pa.field("category", pa.int8()),                          # 1..4
       pa.field("sim_version", pa.string(), nullable=False),
       pa.field("mjcf_sha256", pa.string()),
       pa.field("wall_time_s", pa.float64(), nullable=False),
       pa.field("created_at", pa.timestamp("us", tz="UTC"), nullable=False),
       pa.field("error", pa.string())]                           # null on success; else the failure, results null
)
"""One row per variant. A failed variant keeps its id, design and error; its results are null."""


@dataclass(frozen=True)
class DatasetInfo:
    """Counts of a stored dataset: rows per base tool, failures, category histogram, files."""

    path: Path
    rows_by_base: dict[str, int]
    failed_by_base: dict[str, int]
    categories: dict[int, int]
    files: int


def store_root(store: str | os.PathLike[str] | None = None) -> Path:
    """``store``, else ``$AFFORDANCE_HOME``, else ``~/.affordance``."""
    chosen = store if store is not None else os.environ.get("AFFORDANCE_HOME") or DEFAULT_HOME
    return Path(chosen).expanduser()


def _checked_name(name: str, what: str) -> str:
    if not _NAME.match(name):
        raise ToolInputError(name, f"not a usable {what} name (letters, digits, '_', '.', '-')")
    return name


def dataset_path(name: str, store: str | os.PathLike[str] | None = None) -> Path:
    """The folder of dataset ``name`` in the store."""
    return store_root(store) / "datasets" / _checked_name(name, "dataset")


def write_batch(rows: Sequence[dict], name: str, store: str | os.PathLike[str] | None = None) -> list[Path]:
    """Write result rows as one atomic batch file per base tool; returns the files written.

    Rows are checked against ``DATASET_SCHEMA`` before anything is written.
    """
    if not rows:
        return []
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
    root = dataset_path(name, store)
    written = []
    for base in sorted(set(table.column("base").to_pylist())):
        part = table.filter(pc.equal(table.column("base"), base))
        digest = hashlib.sha256("\n".join(sorted(part.column("variant_id").to_pylist())).encode()).hexdigest()
        path = root / f"base={_checked_name(base, 'base tool')}" / f"batch-{digest[:16]}.parquet"
        with atomic_path(path) as tmp:
            pq.write_table(part, tmp)
        written.append(path)
    return written


def dataset_files(name: str, store: str | os.PathLike[str] | None = None) -> list[Path]:
    """The dataset's batch files (temporary files of interrupted writes aside), sorted."""
    return sorted(dataset_path(name, store).glob("base=*/*.parquet"))


def _read_file(path: Path) -> pa.Table:
    table = read_table(path)
    if "base_key" not in table.schema.names and "base" in table.schema.names:
        column = pa.array([LEGACY_BASE_KEY] * table.num_rows, pa.string())
        table = table.add_column(table.schema.get_field_index("base") + 1, DATASET_SCHEMA.field("base_key"), column)
    detail = schema_mismatch(table, DATASET_SCHEMA)
    if detail:
        raise ToolInputError(path, f"does not match the dataset schema ({detail})")
    base = path.parent.name.removeprefix("base=")
    if table.num_rows and set(table.column("base").to_pylist()) != {base}:
        raise ToolInputError(path, f"holds rows of another base tool than its partition '{base}'")
    return table


def read_dataset(name: str, store: str | os.PathLike[str] | None = None, *,
                 include_failed: bool = False) -> pa.Table:
    """The dataset as one table, one row per variant id, sorted by base and id (empty if none).

    Failed variants are left out unless ``include_failed``.
    """
    tables = [_read_file(path) for path in dataset_files(name, store)]
    table = pa.concat_tables(tables) if tables else DATASET_SCHEMA.empty_table()
    if table.num_rows:
        current = base_keys_of(table)
        table = table.filter(pa.array([current[base] == key for base, key in zip(
            table.column("base").to_pylist(), table.column("base_key").to_pylist())]))
        # one row per id: a success over a failure, then the newest
        order = table.append_column("_failed", pc.is_valid(table.column("error"))).sort_by(
            [("variant_id", "ascending"), ("_failed", "ascending"), ("created_at", "descending")])
        ids = order.column("variant_id").to_pylist()
        first = [i for i, vid in enumerate(ids) if i == 0 or vid != ids[i - 1]]
        table = order.take(first).drop_columns(["_failed"])
    if not include_failed:
        table = table.filter(pc.is_null(table.column("error")))
    return table.sort_by([("base", "ascending"), ("variant_id", "ascending")])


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
    return DatasetInfo(path=path, rows_by_base=rows, failed_by_base=fails,
                       categories=dict(sorted(categories.items())), files=len(dataset_files(name, store)))

"""Variant tables: the model vectors a sweep or a Sobol design asks for, as Parquet.

Schema (one row per variant, keyed by ``variant_id``): ``variant_id``,
``base``, ``method`` (sweep | sobol | local), ``parameter`` (the entry a sweep
changed; null for the base and for Sobol), ``task`` (what the variant is
simulated for; a table written before tasks reads as hammering's), and the
ten vector entries by name (float64, m and rad). Writes are atomic; reads
check the schema.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from affordance_core.errors import ToolInputError
from affordance_core.io import atomic_path
from affordance_core.model import VECTOR_NAMES
from affordance_core.task import DEFAULT_TASK
from affordance_core.variants import Variant
from storage._parquet import read_table, schema_mismatch

VARIANT_SCHEMA = pa.schema(
    [pa.field("variant_id", pa.string(), nullable=False), pa.field("base", pa.string(), nullable=False),
     pa.field("method", pa.string(), nullable=False), pa.field("parameter", pa.string()),
     pa.field("task", pa.string(), nullable=False)]
    + [pa.field(name, pa.float64(), nullable=False) for name in VECTOR_NAMES]
)


def write_variants(variants: Sequence[Variant], path: str | os.PathLike[str]) -> Path:
    """Write variants as one Parquet file (atomic: a temporary file renamed into place)."""
    path = Path(path)
    if path.suffix.lower() != ".parquet":
        raise ToolInputError(path, "a variant table must be a .parquet file")
    rows = [v.to_dict() for v in variants]
    ids = [r["variant_id"] for r in rows]
    if len(set(ids)) != len(ids):
        raise ValueError("variant ids must be unique")
    table = pa.Table.from_pylist(rows, schema=VARIANT_SCHEMA)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def read_variants(path: str | os.PathLike[str]) -> list[Variant]:
    """Read a variant table back, refusing files whose schema differs."""
    path = Path(path)
    if not path.is_file():
        raise ToolInputError(path, "no such variant table")
    table = read_table(path)
    if "task" not in table.schema.names and "parameter" in table.schema.names:
        table = table.add_column(table.schema.get_field_index("parameter") + 1, VARIANT_SCHEMA.field("task"),
                                 pa.array([DEFAULT_TASK] * table.num_rows, pa.string()))
    detail = schema_mismatch(table, VARIANT_SCHEMA)
    if detail:
        raise ToolInputError(path, f"not a variant table ({detail})")
    variants = []
    for row in table.to_pylist():
        try:
            variant = Variant(row["base"], row["method"], row["parameter"], tuple(row[n] for n in VECTOR_NAMES),
                              row["task"])
        except ValueError as err:
            raise ToolInputError(path, f"variant {row['variant_id']}: {err}") from None
        if variant.variant_id != row["variant_id"]:
            raise ToolInputError(path, f"variant {row['variant_id']} does not match its vector "
                                       "(written by another simulator version?)")
        variants.append(variant)
    return variants

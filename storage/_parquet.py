"""Checked Parquet reads shared by the dataset and variant tables."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from affordance_core.errors import ToolInputError


def read_table(path: Path) -> pa.Table:
    """Read one Parquet file; an unreadable one raises ``ToolInputError`` naming it."""
    try:
        return pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as err:
        raise ToolInputError(path, f"not a readable Parquet file ({err})") from None


def schema_mismatch(table: pa.Table, schema: pa.Schema) -> str | None:
    """How a table's schema differs from ``schema`` (missing, unknown columns, or types), else None."""
    if table.schema.equals(schema, check_metadata=False):
        return None
    missing = sorted(set(schema.names) - set(table.schema.names))
    extra = sorted(set(table.schema.names) - set(schema.names))
    return "; ".join(filter(None, [missing and f"missing columns: {', '.join(missing)}",
                                   extra and f"unknown columns: {', '.join(extra)}"])) or "column types differ"

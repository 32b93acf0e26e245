"""The Parquet dataset store: round trip, idempotent rewrites, failures, bad files reported by path."""

from datetime import datetime, timedelta, timezone

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from affordance_core.errors import ToolInputError
from affordance_core.model import VECTOR_NAMES
from storage.dataset import (DATASET_SCHEMA, LEGACY_BASE_KEY, base_keys, dataset_files, dataset_info, dataset_path,
                             read_dataset, store_root, stored_variants, write_batch)

T0 = datetime(2026, 1, 1, tzinfo=timezone.utc)


def row(vid: str, base: str = "hammer", *, error: str | None = None, depth_m: float = 0.012,
        at: datetime = T0, key: str = "k1") -> dict:
    design = {"variant_id": vid, "base": base, "base_key": key, "method": "sweep", "parameter": "a1", "method_params": '{"steps": 18}',
              "requested_vector": [0.1] * 10, "sim_version": "2", "wall_time_s": 0.3, "created_at": at,
              "error": error}
    if error is not None:
        return design
    return {**design, **{n: 0.1 for n in VECTOR_NAMES}, "inertia_1_kg_m2": 1e-4, "inertia_2_kg_m2": 2e-3,
            "inertia_3_kg_m2": 2e-3, "mass_kg": 0.7, "density_kg_m3": 2000.0, "com_x_m": 0.01, "com_y_m": 0.0,
            "com_z_m": 0.2, "x_offset_m": 0.05, "trial_depths_m": [depth_m] * 10, "trial_statuses": ["ok"] * 10,
            "mode_depth_m": depth_m, "category": 4, "mjcf_sha256": "ab" * 32}


def test_store_root_precedence(tmp_path, monkeypatch):
    monkeypatch.setenv("AFFORDANCE_HOME", str(tmp_path / "env"))
    assert store_root(tmp_path / "flag") == tmp_path / "flag"
    assert store_root() == tmp_path / "env"
    monkeypatch.delenv("AFFORDANCE_HOME")
    assert store_root().name == ".affordance"


def test_round_trip_partitioned_by_dataset_and_base(tmp_path):
    rows = [row("a1"), row("a2"), row("p1", "pencil")]
    files = write_batch(rows, "demo", tmp_path)
    assert sorted(f.parent.name for f in files) == ["base=hammer", "base=pencil"]
    assert all(f.parent.parent == tmp_path / "datasets" / "demo" for f in files)
    table = read_dataset("demo", tmp_path)
    assert table.schema.equals(DATASET_SCHEMA)
    assert table.column("variant_id").to_pylist() == ["a1", "a2", "p1"]
    back = table.to_pylist()[0]
    assert back["trial_depths_m"] == [0.012] * 10 and back["created_at"] == T0 and back["category"] == 4
    info = dataset_info("demo", tmp_path)
    assert info.rows_by_base == {"hammer": 2, "pencil": 1} and info.categories == {4: 3} and info.files == 2


def test_rewrites_neither_duplicate_nor_lose_rows(tmp_path):
    write_batch([row("a1"), row("a2")], "demo", tmp_path)
    write_batch([row("a1"), row("a2")], "demo", tmp_path)  # the same batch again: replaced, same file
    write_batch([row("a2", at=T0 + timedelta(1)), row("a3")], "demo", tmp_path)
    assert len(dataset_files("demo", tmp_path)) == 2
    table = read_dataset("demo", tmp_path)
    assert table.column("variant_id").to_pylist() == ["a1", "a2", "a3"]
    assert table.column("created_at").to_pylist()[1] == T0 + timedelta(1)  # the newest row of a2


def test_failures_kept_apart_and_replaced_by_a_later_success(tmp_path):
    write_batch([row("a1"), row("a2", error="RuntimeError: boom")], "demo", tmp_path)
    assert stored_variants("demo", tmp_path) == {"a1": "k1"}
    failed = read_dataset("demo", tmp_path, include_failed=True).to_pylist()
    assert failed[1]["error"] == "RuntimeError: boom" and failed[1]["mode_depth_m"] is None
    assert dataset_info("demo", tmp_path).failed_by_base == {"hammer": 1}
    write_batch([row("a2", at=T0 - timedelta(1))], "demo", tmp_path)  # an older success still beats the failure
    assert read_dataset("demo", tmp_path, include_failed=True).column("error").to_pylist() == [None, None]


def test_rows_of_a_changed_base_replace_the_old_ones(tmp_path):
    write_batch([row("a0"), row("a1"), row("a2"), row("p1", "pencil")], "demo", tmp_path)
    # the hammer changed (say its mass): a1 redone, a2 failed on the new version, a0 not redone yet
    write_batch([row("a1", at=T0 + timedelta(1), key="k2", depth_m=0.002),
                 row("a2", at=T0 + timedelta(1), key="k2", error="ValueError: no")], "demo", tmp_path)
    assert base_keys("demo", tmp_path) == {"hammer": "k2", "pencil": "k1"}
    assert stored_variants("demo", tmp_path) == {"a1": "k2", "p1": "k1"}  # no row of the old hammer counts
    assert read_dataset("demo", tmp_path).column("mode_depth_m").to_pylist() == [0.002, 0.012]
    assert read_dataset("demo", tmp_path, include_failed=True).column("error").to_pylist() == [
        None, "ValueError: no", None]
    # and back to the first version: its rows count again once one is newest
    write_batch([row("a0", at=T0 + timedelta(2))], "demo", tmp_path)
    assert stored_variants("demo", tmp_path) == {"a0": "k1", "a1": "k1", "a2": "k1", "p1": "k1"}


def test_files_from_before_base_keys_read_as_legacy(tmp_path):
    table = pa.Table.from_pylist([row("a1")], schema=DATASET_SCHEMA).drop_columns(["base_key"])
    path = dataset_path("old", tmp_path) / "base=hammer" / "batch-0000000000000000.parquet"
    path.parent.mkdir(parents=True)
    pq.write_table(table, path)
    assert stored_variants("old", tmp_path) == {"a1": LEGACY_BASE_KEY}
    assert read_dataset("old", tmp_path).schema.equals(DATASET_SCHEMA)


def test_rows_outside_the_schema_are_refused(tmp_path):
    with pytest.raises(ValueError, match="dataset schema"):
        write_batch([{**row("a1"), "colour": "red"}], "demo", tmp_path)
    with pytest.raises(ValueError, match="unique"):
        write_batch([row("a1"), row("a1")], "demo", tmp_path)
    with pytest.raises(ToolInputError, match="dataset name"):
        dataset_path("../escape", tmp_path)
    assert not (tmp_path / "datasets").exists()


def test_corrupt_and_mismatched_files_are_reported_with_their_path(tmp_path):
    write_batch([row("a1")], "demo", tmp_path)
    corrupt = dataset_path("demo", tmp_path) / "base=hammer" / "batch-corrupt.parquet"
    corrupt.write_bytes(b"PAR1 not really")
    with pytest.raises(ToolInputError, match="batch-corrupt.parquet: not a readable Parquet file"):
        read_dataset("demo", tmp_path)
    corrupt.unlink()
    other = dataset_path("demo", tmp_path) / "base=hammer" / "batch-other.parquet"
    pq.write_table(pa.table({"variant_id": ["x"], "colour": ["red"]}), other)
    with pytest.raises(ToolInputError, match=r"batch-other.parquet: does not match the dataset schema \(missing"):
        read_dataset("demo", tmp_path)
    assert other.exists()  # reported, never removed
    other.unlink()
    misplaced = dataset_path("demo", tmp_path) / "base=pencil" / "batch-x.parquet"
    misplaced.parent.mkdir()
    pq.write_table(pa.Table.from_pylist([row("a9")], schema=DATASET_SCHEMA), misplaced)
    with pytest.raises(ToolInputError, match="base=pencil/batch-x.parquet: holds rows of another base tool"):
        read_dataset("demo", tmp_path)


def test_interrupted_writes_leave_no_visible_file(tmp_path):
    write_batch([row("a1")], "demo", tmp_path)
    leftover = dataset_path("demo", tmp_path) / "base=hammer" / ".batch-0123.parquet.abc.tmp"
    leftover.write_bytes(b"half a file")
    assert read_dataset("demo", tmp_path).num_rows == 1

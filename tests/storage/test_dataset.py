"""The Parquet dataset store: round trip, idempotent rewrites, failures and old versions kept beside the
dataset, plain Parquet readers, locks, old-layout datasets, bad files reported by path."""

import multiprocessing
from datetime import datetime, timedelta, timezone

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest

from affordance_core.errors import ToolInputError
from affordance_core.model import VECTOR_NAMES
from storage.dataset import (DATASET_SCHEMA, LEGACY_BASE_KEY, LEGACY_COLUMNS, aside_path, base_keys, claim_bases,
                             dataset_files, dataset_info, dataset_path, dataset_task, default_dataset, failed_path,
                             read_dataset, require_trials, store_root, stored_variants, upgrade_layout, version_ids,
                             write_batch)

T0 = datetime(2026, 1, 1, tzinfo=timezone.utc)


def row(vid: str, base: str = "hammer", *, error: str | None = None, depth_m: float = 0.012,
        at: datetime = T0, key: str = "k1", task: str = "hammering") -> dict:
    design = {"variant_id": vid, "base": base, "base_key": key, "task": task, "method": "sweep", "parameter": "a1",
              "method_params": '{"steps": 18}',
              "requested_vector": [0.1] * 10, "sim_version": "2", "wall_time_s": 0.3, "created_at": at,
              "error": error}
    if error is not None:
        return design
    return {**design, **{n: 0.1 for n in VECTOR_NAMES}, "inertia_1_kg_m2": 1e-4, "inertia_2_kg_m2": 2e-3,
            "inertia_3_kg_m2": 2e-3, "mass_kg": 0.7, "density_kg_m3": 2000.0, "com_x_m": 0.01, "com_y_m": 0.0,
            "com_z_m": 0.2, "x_offset_m": 0.05, "blow_depth_m": 0.01, "box_clearance_m": 0.028,
            "trial_outcomes": [depth_m] * 10,
            "trial_statuses": ["ok"] * 10, "outcome": depth_m, "category": 4, "mjcf_sha256": "ab" * 32}


def test_store_root_precedence(tmp_path, monkeypatch):
    monkeypatch.setenv("AFFORDANCE_HOME", str(tmp_path / "env"))
    assert store_root(tmp_path / "flag") == tmp_path / "flag"
    assert store_root() == tmp_path / "env"
    monkeypatch.delenv("AFFORDANCE_HOME")
    assert store_root().name == ".affordance"


def plain_ids(folder) -> list[str]:
    """The variant ids any Parquet reader finds in a folder, as it is: pandas, then pyarrow.dataset."""
    by_pandas = sorted(pd.read_parquet(folder)["variant_id"])
    assert sorted(pads.dataset(folder).to_table().column("variant_id").to_pylist()) == by_pandas
    return by_pandas


def test_round_trip_one_folder_per_base(tmp_path):
    rows = [row("a1"), row("a2"), row("p1", "pencil")]
    files = write_batch(rows, "demo", tmp_path)
    assert sorted(f.parent.name for f in files) == ["hammer", "pencil"]
    assert all(f.parent.parent == tmp_path / "datasets" / "demo" for f in files)
    table = read_dataset("demo", tmp_path)
    assert table.schema.equals(DATASET_SCHEMA)
    assert table.column("variant_id").to_pylist() == ["a1", "a2", "p1"]
    back = table.to_pylist()[0]
    assert back["trial_outcomes"] == [0.012] * 10 and back["created_at"] == T0 and back["category"] == 4
    info = dataset_info("demo", tmp_path)
    assert info.rows_by_base == {"hammer": 2, "pencil": 1} and info.categories == {4: 3} and info.files == 2
    frame = pd.read_parquet(dataset_path("demo", tmp_path))  # the base column is the rows' own, a string
    assert sorted(frame["base"]) == ["hammer", "hammer", "pencil"] and not isinstance(frame["base"].dtype, pd.CategoricalDtype)


def test_rewrites_neither_duplicate_nor_lose_rows(tmp_path):
    write_batch([row("a1"), row("a2")], "demo", tmp_path)
    assert write_batch([row("a1"), row("a2")], "demo", tmp_path) == []  # the same batch again: nothing new
    write_batch([row("a2", at=T0 + timedelta(1)), row("a3")], "demo", tmp_path)
    assert len(dataset_files("demo", tmp_path)) == 2
    table = read_dataset("demo", tmp_path)
    assert table.column("variant_id").to_pylist() == ["a1", "a2", "a3"]
    assert table.column("created_at").to_pylist()[1] == T0  # a2 as first stored, never a second copy
    assert plain_ids(dataset_path("demo", tmp_path)) == ["a1", "a2", "a3"]


def test_failures_kept_beside_the_dataset_and_replaced_by_a_later_success(tmp_path):
    write_batch([row("a1"), row("a2", error="RuntimeError: boom")], "demo", tmp_path)
    assert stored_variants("demo", tmp_path) == {"a1": "k1"}
    assert plain_ids(dataset_path("demo", tmp_path)) == ["a1"]  # a plain reader sees no failed row
    assert plain_ids(failed_path("demo", tmp_path)) == ["a2"]
    failed = read_dataset("demo", tmp_path, include_failed=True).to_pylist()
    assert failed[1]["error"] == "RuntimeError: boom" and failed[1]["outcome"] is None
    assert dataset_info("demo", tmp_path).failed_by_base == {"hammer": 1}
    write_batch([row("a2", at=T0 - timedelta(1))], "demo", tmp_path)  # an older success still beats the failure
    assert read_dataset("demo", tmp_path, include_failed=True).column("error").to_pylist() == [None, None]
    assert plain_ids(dataset_path("demo", tmp_path)) == ["a1", "a2"]
    assert not list(failed_path("demo", tmp_path).rglob("*.parquet"))  # resolved, kept further aside
    assert dataset_info("demo", tmp_path).failed_by_base == {}


def test_rows_of_a_changed_base_are_set_aside_and_come_back_with_their_version(tmp_path):
    write_batch([row("a0"), row("a1"), row("a2"), row("p1", "pencil")], "demo", tmp_path)
    # the hammer changed (say its mass): a1 redone, a2 failed on the new version, a0 not redone yet
    write_batch([row("a1", at=T0 + timedelta(1), key="k2", depth_m=0.002),
                 row("a2", at=T0 + timedelta(1), key="k2", error="ValueError: no")], "demo", tmp_path)
    assert base_keys("demo", tmp_path) == {"hammer": "k2", "pencil": "k1"}
    assert stored_variants("demo", tmp_path) == {"a1": "k2", "p1": "k1"}  # no row of the old hammer counts
    assert read_dataset("demo", tmp_path).column("outcome").to_pylist() == [0.002, 0.012]
    assert plain_ids(dataset_path("demo", tmp_path)) == ["a1", "p1"]
    assert read_dataset("demo", tmp_path, include_failed=True).column("error").to_pylist() == [
        None, "ValueError: no", None]
    assert version_ids("demo", "hammer", "k1", tmp_path) == {"a0", "a1", "a2"}
    # and back to the first version: its rows come back, the second version's go aside
    write_batch([row("a3", at=T0 + timedelta(2))], "demo", tmp_path)
    assert stored_variants("demo", tmp_path) == {"a0": "k1", "a1": "k1", "a2": "k1", "a3": "k1", "p1": "k1"}
    assert plain_ids(dataset_path("demo", tmp_path)) == ["a0", "a1", "a2", "a3", "p1"]
    assert version_ids("demo", "hammer", "k2", tmp_path) == {"a1"}
    with pytest.raises(ValueError, match="one version of each base"):
        write_batch([row("a5", key="k1"), row("a6", key="k3")], "demo", tmp_path)


def _old_schema(rows, drop_key=False) -> pa.Table:
    """Rows as files written before datasets had a task held them: hammering's depth columns, no task."""
    table = pa.Table.from_pylist(rows, schema=DATASET_SCHEMA).drop_columns(["task"])
    old_names = {"trial_outcomes": "trial_depths_m", "outcome": "mode_depth_m"}
    assert all(LEGACY_COLUMNS[old] == new for new, old in old_names.items())
    table = table.rename_columns([old_names.get(n, n) for n in table.schema.names])
    return table.drop_columns(["base_key"]) if drop_key else table


def _old_layout(store, rows, drop_key=False):
    table = _old_schema(rows, drop_key)
    path = dataset_path("old", store) / "base=hammer" / "batch-0000000000000000.parquet"
    path.parent.mkdir(parents=True)
    pq.write_table(table, path)
    return path


def test_files_whose_score_was_the_mode_read_as_outcomes(tmp_path):
    """A task's score became its trials' aggregate (lifting's is their mean): ``mode_outcome`` is ``outcome``."""
    write_batch([row("a1", depth_m=0.004)], "demo", tmp_path)
    path = dataset_path("demo", tmp_path) / "pencil" / "old.parquet"
    path.parent.mkdir()
    table = pa.Table.from_pylist([row("p1", "pencil", depth_m=0.002)], schema=DATASET_SCHEMA)
    pq.write_table(table.rename_columns(["mode_outcome" if n == "outcome" else n for n in table.schema.names]), path)
    assert read_dataset("demo", tmp_path).column("outcome").to_pylist() == [0.004, 0.002]
    # The next write rewrites it in the current schema, and takes a row of the old names (Prefect's result
    # cache keeps the rows an older version returned).
    cached = {("mode_outcome" if k == "outcome" else k): v for k, v in row("a2", depth_m=0.006).items()}
    write_batch([cached], "demo", tmp_path)
    assert pq.read_schema(path).equals(DATASET_SCHEMA, check_metadata=False)
    assert sorted(pd.read_parquet(dataset_path("demo", tmp_path))["outcome"]) == [0.002, 0.004, 0.006]


@pytest.mark.parametrize("missing", [("blow_depth_m", "box_clearance_m"), ("box_clearance_m",)])
def test_files_from_before_the_ideal_blow_or_the_clearance_read_with_them_null_and_are_not_learnt_from(
        tmp_path, missing):
    from affordance_core.learning import OURS, PREDICTOR_SPECS, training_rows

    write_batch([row("a1")], "demo", tmp_path)
    path = dataset_path("demo", tmp_path) / "pencil" / "old.parquet"
    path.parent.mkdir()
    old = pa.Table.from_pylist([row("p1", "pencil")], schema=DATASET_SCHEMA).drop_columns(list(missing))
    pq.write_table(old, path)
    table = read_dataset("demo", tmp_path)
    assert table.schema.equals(DATASET_SCHEMA, check_metadata=False)
    assert table.column("box_clearance_m").to_pylist() == [0.028, None]
    assert table.column("blow_depth_m").to_pylist() == [0.01, None if "blow_depth_m" in missing else 0.01]
    _, _, _, bases = training_rows(table, PREDICTOR_SPECS[OURS])  # MB+IM reads the column: the old row is left out
    assert bases == ["hammer"]


def test_files_from_before_base_keys_read_as_legacy(tmp_path):
    _old_layout(tmp_path, [row("a1")], drop_key=True)
    assert stored_variants("old", tmp_path) == {"a1": LEGACY_BASE_KEY}
    assert read_dataset("old", tmp_path).schema.equals(DATASET_SCHEMA)


def test_files_from_before_tasks_read_as_hammering_with_their_depths_as_outcomes(tmp_path):
    write_batch([row("a1", depth_m=0.004)], "demo", tmp_path)
    path = dataset_path("demo", tmp_path) / "pencil" / "old.parquet"
    path.parent.mkdir()
    pq.write_table(_old_schema([row("p1", "pencil", depth_m=0.002)]), path)
    assert "mode_depth_m" in pq.read_schema(path).names and "task" not in pq.read_schema(path).names
    table = read_dataset("demo", tmp_path)
    assert table.column("task").to_pylist() == ["hammering", "hammering"]
    assert table.column("outcome").to_pylist() == [0.004, 0.002]
    assert dataset_task("demo", tmp_path) == "hammering"
    # the next write rewrites the old file in the current schema, in place, so plain readers see one schema
    write_batch([row("a2")], "demo", tmp_path)
    assert pq.read_schema(path).equals(DATASET_SCHEMA, check_metadata=False)
    assert sorted(pd.read_parquet(dataset_path("demo", tmp_path))["outcome"]) == [0.002, 0.004, 0.012]
    assert read_dataset("demo", tmp_path).column("variant_id").to_pylist() == ["a1", "a2", "p1"]


def test_a_dataset_holds_one_trial_count(tmp_path):
    write_batch([row("a1"), row("a2", error="RuntimeError: x")], "demo", tmp_path)
    table = read_dataset("demo", tmp_path, include_failed=True)
    require_trials(table, 10, "demo")  # the failure's null trials do not count
    with pytest.raises(ToolInputError, match="demo: holds rows of 10 trials, not 3"):
        require_trials(table, 3, "demo")
    require_trials(read_dataset("empty", tmp_path), 3, "empty")  # nothing stored: any count


def test_a_dataset_holds_one_task(tmp_path):
    assert dataset_task("demo", tmp_path) is None and dataset_info_task_free(tmp_path)
    assert default_dataset() == "default" and default_dataset("lifting_pancake") == "lifting_pancake"
    write_batch([row("l1", "spatula", depth_m=0.9, task="lifting_pancake")], "demo", tmp_path)
    assert dataset_task("demo", tmp_path) == "lifting_pancake"
    assert dataset_info("demo", tmp_path).task == "lifting_pancake"
    with pytest.raises(ToolInputError, match="holds rows of task lifting_pancake, not hammering"):
        write_batch([row("a1")], "demo", tmp_path)
    with pytest.raises(ValueError, match="rows of an unknown task: juggling"):
        write_batch([row("j1", task="juggling")], "other", tmp_path)
    with pytest.raises(ValueError, match="rows of one task"):
        write_batch([row("a1", "spatula", task="lifting_pancake"), row("a2", "spatula")], "other", tmp_path)
    assert read_dataset("demo", tmp_path).column("variant_id").to_pylist() == ["l1"]
    assert not dataset_path("other", tmp_path).exists() or not dataset_files("other", tmp_path)


def dataset_info_task_free(store) -> bool:
    """A dataset not yet written has no task, and no folder to count."""
    with pytest.raises(ToolInputError, match="no such dataset"):
        dataset_info("demo", store)
    return True


def test_an_old_layout_dataset_is_rewritten_for_plain_readers(tmp_path):
    old = _old_layout(tmp_path, [row("a1"), row("a2", error="RuntimeError: x"), row("a3", key="k0"),
                                 row("a1", at=T0 - timedelta(1), error="RuntimeError: y")])
    with pytest.raises(pa.ArrowTypeError):  # why: the base= folder clashes with the base column
        pd.read_parquet(dataset_path("old", tmp_path))
    before = read_dataset("old", tmp_path, include_failed=True)
    assert before.column("variant_id").to_pylist() == ["a1", "a2"]
    assert upgrade_layout("old", tmp_path) and not upgrade_layout("old", tmp_path)
    assert read_dataset("old", tmp_path, include_failed=True).equals(before)
    assert plain_ids(dataset_path("old", tmp_path)) == ["a1"]
    assert version_ids("old", "hammer", "k0", tmp_path) == {"a3"}
    assert (aside_path("old", tmp_path) / "legacy" / "base=hammer" / old.name).is_file()  # kept, never deleted


def test_rows_outside_the_schema_are_refused(tmp_path):
    with pytest.raises(ValueError, match="dataset schema"):
        write_batch([{**row("a1"), "colour": "red"}], "demo", tmp_path)
    with pytest.raises(ValueError, match="unique"):
        write_batch([row("a1"), row("a1")], "demo", tmp_path)
    with pytest.raises(ToolInputError, match="dataset name"):
        dataset_path("../escape", tmp_path)
    with pytest.raises(ToolInputError, match="base tool name"):
        write_batch([row("a1", "_hidden")], "demo", tmp_path)  # a folder plain readers would skip
    assert not (tmp_path / "datasets").exists()


def test_corrupt_and_mismatched_files_are_reported_with_their_path(tmp_path):
    write_batch([row("a1")], "demo", tmp_path)
    corrupt = dataset_path("demo", tmp_path) / "hammer" / "corrupt.parquet"
    corrupt.write_bytes(b"PAR1 not really")
    with pytest.raises(ToolInputError, match="hammer/corrupt.parquet: not a readable Parquet file"):
        read_dataset("demo", tmp_path)
    with pytest.raises(ToolInputError, match="corrupt.parquet"):  # never written over
        write_batch([row("a2")], "demo", tmp_path)
    corrupt.unlink()
    other = dataset_path("demo", tmp_path) / "hammer" / "other.parquet"
    pq.write_table(pa.table({"variant_id": ["x"], "colour": ["red"]}), other)
    with pytest.raises(ToolInputError, match=r"other.parquet: does not match the dataset schema \(missing"):
        read_dataset("demo", tmp_path)
    assert other.exists()  # reported, never removed
    other.unlink()
    misplaced = dataset_path("demo", tmp_path) / "pencil" / "x.parquet"
    misplaced.parent.mkdir()
    pq.write_table(pa.Table.from_pylist([row("a9")], schema=DATASET_SCHEMA), misplaced)
    with pytest.raises(ToolInputError, match="pencil/x.parquet: holds rows of another base tool"):
        read_dataset("demo", tmp_path)


def test_interrupted_writes_leave_no_visible_file(tmp_path):
    write_batch([row("a1")], "demo", tmp_path)
    leftover = dataset_path("demo", tmp_path) / "hammer" / ".0123.parquet.abc.tmp"
    leftover.write_bytes(b"half a file")
    assert read_dataset("demo", tmp_path).num_rows == 1
    assert plain_ids(dataset_path("demo", tmp_path)) == ["a1"]


def _write_many(args):
    store, start = args
    for i in range(start, start + 40, 4):  # overlapping ranges from each writer
        write_batch([row(f"v{j:03d}") for j in range(i, i + 8)], "demo", store)


def test_concurrent_writers_leave_one_row_per_id(tmp_path):
    with multiprocessing.get_context("spawn").Pool(3) as pool:
        pool.map(_write_many, [(str(tmp_path), 0), (str(tmp_path), 2), (str(tmp_path), 4)])
    ids = plain_ids(dataset_path("demo", tmp_path))
    assert ids == sorted(set(ids)) and len(ids) == 48  # v000 .. v047


def _claim_then_report(args):
    store, queue = args
    with claim_bases("demo", ["hammer"], store, on_wait=lambda base: queue.put(f"waiting for {base}")):
        queue.put("claimed")


def test_a_claimed_base_waits_for_its_claimant(tmp_path):
    context = multiprocessing.get_context("spawn")
    queue = context.Manager().Queue()
    with claim_bases("demo", ["pencil", "hammer"], tmp_path):
        child = context.Process(target=_claim_then_report, args=((str(tmp_path), queue),))
        child.start()
        assert queue.get(timeout=60) == "waiting for hammer"  # hang guard
        assert queue.empty()
    child.join(60)
    assert queue.get(timeout=60) == "claimed"

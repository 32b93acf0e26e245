"""generate_dataset against a real Prefect server: a tiny dataset, retries, failures, timeouts, a kill, an
interrupt and their reruns, concurrent runs, plain Parquet readers, a local Dask cluster and a Dask scheduler
with worker processes started as a user starts them."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

import affordance_core.rows as dataset_rows
import flows.generate as generate
import tasks.simulate as simulate
from flows.generate import generate_dataset
from storage.dataset import dataset_files, dataset_path, read_dataset, stored_variants
from tests.conftest import REPO_ROOT

VOLATILE = ("created_at", "wall_time_s")


def rows(name, store):
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in read_dataset(name, store).to_pylist()]


@pytest.fixture
def first_variants(monkeypatch):
    """Only the first k variants of each design, so a flow test simulates a handful."""
    design = generate.design_variants

    def limit(k):
        monkeypatch.setattr(generate, "design_variants", lambda *a, **kw: design(*a, **kw)[:k])
    return limit


@pytest.fixture
def uncached(monkeypatch):
    """simulate_variant without its cache and retry delays; returns the monkeypatch to swap rows.variant_row."""
    monkeypatch.setattr(generate, "simulate_variant",
                        simulate.simulate_variant.with_options(refresh_cache=True, retry_delay_seconds=0))
    return monkeypatch


def test_tiny_dataset_then_rerun_served_from_store(prefect_server, tmp_path):
    summary = generate_dataset(["pencil"], steps=1, dataset="tiny", store=str(tmp_path), batch_rows=8)
    assert (summary.designed, summary.done, summary.failed, summary.stored) == (19, 19, 0, 0)
    table = read_dataset("tiny", tmp_path)
    assert table.num_rows == 19 and len(set(table.column("variant_id").to_pylist())) == 19
    assert len(dataset_files("tiny", tmp_path)) == 3  # batches of 8, 8, 3
    assert all(len(d) == 10 for d in table.column("trial_outcomes").to_pylist())
    assert set(table.column("category").to_pylist()) == {1}  # a pencil drives no nail
    again = generate_dataset(["pencil"], steps=1, dataset="tiny", store=str(tmp_path))
    assert (again.stored, again.done) == (19, 0)
    # Another dataset of the same variants: every task is served from the task cache.
    cached = generate_dataset(["pencil"], steps=1, dataset="copy", store=str(tmp_path))
    assert cached.cached == cached.done == 19
    assert rows("copy", tmp_path) == rows("tiny", tmp_path)
    info = subprocess.run([sys.executable, "-m", "affordance", "dataset", "info", "tiny", "--store", str(tmp_path),
                           "--json"], capture_output=True, text=True, cwd=REPO_ROOT)
    assert info.returncode == 0, info.stderr
    payload = json.loads(info.stdout)
    assert payload["rows_by_base"] == {"pencil": 19} and payload["categories"] == {"1": 19}
    assert payload["schema"]["outcome"] == "double"


def test_a_task_that_raises_once_is_retried(prefect_server, tmp_path, first_variants, uncached):
    first_variants(3)
    seen, lock, real = set(), threading.Lock(), dataset_rows.variant_row

    def flaky(base, key, variant, *args):
        with lock:
            first = variant.variant_id not in seen
            seen.add(variant.variant_id)
        if first:
            raise RuntimeError("transient")
        return real(base, key, variant, *args)

    uncached.setattr(dataset_rows, "variant_row", flaky)
    summary = generate_dataset(["hammer"], steps=1, dataset="flaky", store=str(tmp_path))
    assert (summary.done, summary.failed) == (3, 0)
    assert read_dataset("flaky", tmp_path).num_rows == 3


def test_a_task_that_always_fails_is_recorded_and_the_rest_complete(prefect_server, tmp_path, first_variants,
                                                                     uncached):
    first_variants(4)  # the base, a1 down, a1 up, a2 down
    calls, real = [], dataset_rows.variant_row
    errors = {None: RuntimeError("the simulator crashed"), "a2": ValueError("this shape can't be realised")}

    def broken(base, key, variant, *args):
        calls.append(variant.parameter)
        if variant.parameter in errors:
            raise errors[variant.parameter]
        return real(base, key, variant, *args)

    uncached.setattr(dataset_rows, "variant_row", broken)
    summary = generate_dataset(["hammer"], steps=1, dataset="broken", store=str(tmp_path))
    assert (summary.done, summary.failed) == (2, 2)
    assert calls.count(None) == 1 + simulate.VARIANT_RETRIES and calls.count("a2") == 1  # a ValueError is final
    table = read_dataset("broken", tmp_path, include_failed=True).to_pylist()
    failed = {r["parameter"]: r for r in table if r["error"] is not None}
    assert failed[None]["error"] == "RuntimeError: the simulator crashed"
    assert failed["a2"]["error"] == "ValueError: this shape can't be realised"
    assert failed["a2"]["outcome"] is None
    assert not {r["variant_id"] for r in failed.values()} & set(stored_variants("broken", tmp_path))  # a rerun tries again


def test_a_changed_base_replaces_its_rows(prefect_server, tmp_path, first_variants, caplog):
    first_variants(2)
    from affordance_core.io import load_tool, save_ply
    from affordance_core.tools import BUILTIN_TOOLS

    path = save_ply(BUILTIN_TOOLS["hammer"].cloud(n_points=4000), tmp_path / "myhammer.ply")
    store = tmp_path / "store"
    kwargs = dict(method="sobol", n=1, dataset="mine", store=str(store), grasp_label=1, action_label=2)

    def run(mass_kg, batch_rows=1):
        return generate_dataset([str(path)], masses={"myhammer": mass_kg}, batch_rows=batch_rows, **kwargs)

    def densities():
        return read_dataset("mine", store).column("density_kg_m3").to_pylist()

    assert (run(0.5).done, run(0.5).stored) == (2, 2)
    light = densities()
    heavier = run(0.8, batch_rows=2)  # the same ids, a new version of the base
    assert (heavier.done, heavier.stored) == (2, 0) and "another version of this base" in caplog.text
    assert densities() == pytest.approx([1.6 * d for d in light])  # a measured mass sets the density
    back = run(0.5)  # the first version's rows were set aside, not lost: they come back, none simulated again
    assert (back.done, back.stored) == (0, 2) and densities() == pytest.approx(light)
    assert run(0.5).stored == 2
    # an edited file: a new base vector, so the base itself gets a new id; no row of the old file counts
    cloud = load_tool(path)
    save_ply(cloud.replace(points=1.1 * cloud.points), path)
    old_keys = set(stored_variants("mine", store).values())
    assert run(0.5).done == 2
    table = read_dataset("mine", store, include_failed=True)
    assert table.num_rows == 2 and not set(table.column("base_key").to_pylist()) & old_keys


def test_rows_of_a_base_whose_features_changed_keep_their_trials(prefect_server, tmp_path, first_variants,
                                                                 monkeypatch):
    first_variants(3)
    first = generate_dataset(["hammer"], steps=1, dataset="kept", store=str(tmp_path))
    before = {r["variant_id"]: r for r in rows("kept", tmp_path)}
    real = dataset_rows.feature_row
    # a feature worked out anew, its version bumped: the base's key changes, its scenes do not
    monkeypatch.setitem(dataset_rows.KEYED_VERSIONS, "hammering", dataset_rows.KEYED_VERSIONS["hammering"] + 1)
    monkeypatch.setattr(dataset_rows, "feature_row", lambda model, task=None: {
        **real(model, task), "blow_depth_m": real(model, task)["blow_depth_m"] + 1.0})
    monkeypatch.setattr(dataset_rows, "variant_row", lambda *a, **kw: pytest.fail("a carried row was simulated"))
    again = generate_dataset(["hammer"], steps=1, dataset="kept", store=str(tmp_path))
    assert (first.done, again.carried, again.done, again.stored, again.failed) == (3, 3, 0, 0, 0)
    after = {r["variant_id"]: r for r in rows("kept", tmp_path)}
    assert after.keys() == before.keys()
    kept = ("trial_outcomes", "trial_statuses", "outcome", "category", "mjcf_sha256", "mass_kg")
    for vid, row in after.items():
        old = before[vid]
        assert row["base_key"] != old["base_key"] and row["blow_depth_m"] == pytest.approx(old["blow_depth_m"] + 1)
        assert {k: row[k] for k in kept} == {k: old[k] for k in kept}
    assert generate_dataset(["hammer"], steps=1, dataset="kept", store=str(tmp_path)).stored == 3


def test_a_timeout_stops_a_running_variant(prefect_server, tmp_path, first_variants, monkeypatch):
    first_variants(1)
    monkeypatch.setattr(generate, "simulate_variant", simulate.simulate_variant.with_options(
        refresh_cache=True, retries=0, timeout_seconds=0.05))
    started = time.perf_counter()
    summary = generate_dataset(["hammer"], steps=1, dataset="slow", store=str(tmp_path))
    assert summary.failed == 1 and time.perf_counter() - started < 30
    error = read_dataset("slow", tmp_path, include_failed=True).column("error").to_pylist()[0]
    assert "TimeoutError" in error


def test_killed_run_then_rerun_equals_an_uninterrupted_run(prefect_server, tmp_path):
    reference = tmp_path / "reference"
    generate_dataset(["pencil"], steps=1, dataset="kill", store=str(reference))
    store = tmp_path / "killed"
    # The child has its own Prefect home, so none of its variants are served from this session's cache.
    env = {**os.environ, "PREFECT_API_URL": prefect_server, "PREFECT_HOME": str(tmp_path / "child-home")}
    cmd = [sys.executable, "-m", "affordance", "generate", "--base", "pencil", "--steps", "1", "--dataset", "kill",
           "--store", str(store), "--batch-rows", "4", "--workers", "1"]
    child = subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    deadline = time.monotonic() + 60
    while not dataset_files("kill", store) and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.05)
    os.killpg(child.pid, signal.SIGKILL)
    child.wait()
    partial = read_dataset("kill", store).num_rows
    assert 0 < partial < 19, "the kill landed after the run had finished"
    rerun = subprocess.run(cmd[:-2] + ["--json"], env=env, cwd=REPO_ROOT, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout.strip().splitlines()[-1])
    assert summary["stored"] == partial and summary["done"] == 19 - partial
    assert rows("kill", store) == rows("kill", reference)


def plain_rows(name, store) -> pd.DataFrame:
    """The dataset folder as pandas reads it, with no help from storage/, sorted by id."""
    frame = pd.read_parquet(dataset_path(name, store))
    return frame.sort_values("variant_id").reset_index(drop=True)


def assert_plain_readers_agree(name, store):
    expected = read_dataset(name, store).to_pandas().sort_values("variant_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(plain_rows(name, store), expected)
    assert expected["variant_id"].is_unique


def test_pandas_reads_exactly_the_current_rows_after_failures_and_a_changed_base(prefect_server, tmp_path,
                                                                                 first_variants, uncached):
    first_variants(2)  # the base itself and one Sobol variant
    from affordance_core.io import save_ply
    from affordance_core.tools import BUILTIN_TOOLS

    path = save_ply(BUILTIN_TOOLS["hammer"].cloud(n_points=4000), tmp_path / "myhammer.ply")
    store = tmp_path / "store"
    real = dataset_rows.variant_row

    def broken(base, key, variant, *args):
        if variant.parameter is None and variant.vector == tuple(base.vector.tolist()):
            raise ValueError("this shape can't be realised")  # the base itself, final at once
        return real(base, key, variant, *args)

    def run(mass_kg):
        return generate_dataset([str(path)], method="sobol", n=1, dataset="mine", store=str(store), grasp_label=1,
                                action_label=2, masses={"myhammer": mass_kg})

    uncached.setattr(dataset_rows, "variant_row", broken)
    first = run(0.5)
    assert (first.done, first.failed) == (1, 1)
    assert_plain_readers_agree("mine", store)  # the failed row is not among them
    uncached.setattr(dataset_rows, "variant_row", real)
    changed = run(0.8)  # a new version of the base: both variants again
    assert (changed.done, changed.failed, changed.stored) == (2, 0, 0)
    assert_plain_readers_agree("mine", store)  # no row of the 0.5 kg version
    assert len(set(plain_rows("mine", store)["density_kg_m3"])) == 1


def test_sigint_to_the_process_group_stops_generate_and_the_rerun_completes(prefect_server, tmp_path):
    store = tmp_path / "store"
    # no PREFECT_API_URL: the command starts its own ephemeral server, which must go with it
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    env["PREFECT_HOME"] = str(tmp_path / "child-home")
    cmd = [sys.executable, "-m", "affordance", "generate", "--base", "pencil", "--steps", "1", "--dataset", "int",
           "--store", str(store), "--batch-rows", "4", "--workers", "1"]
    child = subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, start_new_session=True)
    deadline = time.monotonic() + 240  # hang guard: the server's start on a loaded machine
    while not dataset_files("int", store) and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.05)
    server = subprocess.run(["ps", "-o", "pid=", "--ppid", str(child.pid)], capture_output=True,
                            text=True).stdout.split()
    os.killpg(child.pid, signal.SIGINT)
    _, stderr = child.communicate(timeout=30)  # hang guard: stopped within seconds, not minutes
    assert child.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1].startswith("interrupted (SIGINT)")
    assert server and not any(os.path.exists(f"/proc/{pid}") for pid in server)  # its server is stopped too
    partial = read_dataset("int", store).num_rows
    assert 0 < partial < 19, "the interrupt landed after the run had finished"
    env["PREFECT_API_URL"] = prefect_server  # the rerun on the session's server, to save a start
    rerun = subprocess.run(cmd + ["--json"], env=env, cwd=REPO_ROOT, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout.strip().splitlines()[-1])
    assert summary["stored"] == partial and summary["done"] == 19 - partial
    ids = plain_rows("int", store)["variant_id"]
    assert len(ids) == 19 and ids.is_unique


def test_two_concurrent_generates_neither_duplicate_nor_redo_work(prefect_server, tmp_path):
    store = tmp_path / "store"
    cmd = [sys.executable, "-m", "affordance", "generate", "--base", "pencil", "--steps", "1", "--dataset", "both",
           "--store", str(store), "--batch-rows", "4", "--json"]
    children = []
    for i in range(2):  # each its own task cache, so neither is served the other's results from it
        env = {**os.environ, "PREFECT_API_URL": prefect_server, "PREFECT_HOME": str(tmp_path / f"home-{i}")}
        children.append(subprocess.Popen(cmd, env=env, cwd=REPO_ROOT, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True))
    summaries = []
    for child in children:
        out, err = child.communicate(timeout=300)  # hang guard
        assert child.returncode == 0, err
        summaries.append(json.loads(out.strip().splitlines()[-1]))
    assert sum(s["done"] for s in summaries) == 19  # one ran them, the other found them stored
    assert sorted(s["stored"] for s in summaries) == [0, 19]
    ids = plain_rows("both", store)["variant_id"]
    assert len(ids) == 19 and ids.is_unique
    assert_plain_readers_agree("both", store)


def test_a_small_flow_on_a_local_dask_cluster(prefect_server, tmp_path, first_variants, uncached):
    first_variants(2)
    summary = generate_dataset(["hammer"], steps=1, dataset="dask", store=str(tmp_path), runner="dask", workers=2)
    assert (summary.done, summary.failed, summary.cached) == (2, 0, 0)  # simulated on the workers, not cached
    assert read_dataset("dask", tmp_path).num_rows == 2


@pytest.fixture
def dask_scheduler(tmp_path):
    """A Dask scheduler and two worker processes (one thread each), started as a user starts them: the
    ``dask scheduler`` and ``dask worker`` commands; stopped after the test."""
    from distributed import Client

    dask = [str(Path(sys.executable).parent / "dask")]  # the environment's own command
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}  # the workers import this package's tasks
    logs = open(tmp_path / "dask.log", "w")
    processes = [subprocess.Popen(dask + ["scheduler", "--scheduler-file", str(scheduler_file), "--port", "0",
                                          "--no-dashboard"], env=env, cwd=REPO_ROOT, stdout=logs, stderr=logs)]
    try:
        deadline = time.monotonic() + 120  # hang guard
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        for _ in range(2):
            processes.append(subprocess.Popen(dask + ["worker", "--scheduler-file", str(scheduler_file), "--nthreads",
                                                      "1", "--no-dashboard", "--no-nanny"], env=env, cwd=REPO_ROOT,
                                              stdout=logs, stderr=logs))
        with Client(scheduler_file=str(scheduler_file), timeout="120s") as client:
            client.wait_for_workers(2, timeout=180)
            yield client
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in processes:
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
        logs.close()


def test_a_dataset_through_a_dask_scheduler_and_two_worker_processes(prefect_server, tmp_path, first_variants,
                                                                     uncached, dask_scheduler):
    first_variants(3)
    address = dask_scheduler.scheduler.address
    summary = generate_dataset(["hammer"], steps=1, dataset="remote", store=str(tmp_path / "store"), runner="dask",
                               dask_address=address)
    assert (summary.done, summary.failed, summary.cached) == (3, 0, 0)
    assert_plain_readers_agree("remote", tmp_path / "store")
    assert plain_rows("remote", tmp_path / "store")["category"].notna().all()
    # the variants ran in the worker processes, not here
    ran = dask_scheduler.run(lambda dask_worker: dask_worker.state.transition_counter)
    assert len(ran) == 2 and sum(ran.values()) > 0

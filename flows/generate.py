"""Dataset generation: design variants of base tools, simulate one Prefect task per variant, store as results arrive.

Every variant is simulated for one task (``affordance_core.task``: hammering
by default), the dataset's: a dataset holds one task's rows.

Variants already stored with results are skipped; the rest fan out on a
thread pool sized to the cores (MuJoCo releases the GIL) or on a Dask
cluster (``DaskTaskRunner``: a scheduler address, or a local cluster of one
process per core), with no change to the task code: tasks are sent plain
picklable data. Results are written in atomic batches, so a killed run keeps
what it finished and a rerun completes it. A run claims its base tools in
the dataset (``storage.dataset.claim_bases``), so a second run into the same
dataset waits for the first and then finds its rows stored instead of
simulating them again. Interrupted (Ctrl-C, SIGTERM), a run writes the rows
already finished, cancels what has not started and re-raises. A progress
artifact follows the run; a table artifact summarises it.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Literal

from prefect import flow, get_run_logger
from prefect.exceptions import TerminationSignal
from prefect.artifacts import create_progress_artifact, create_table_artifact, update_progress_artifact
from prefect.futures import as_completed
from prefect.task_runners import ThreadPoolTaskRunner

from affordance_core.assembly import BASE_POINTS
from affordance_core.errors import ToolInputError
from affordance_core.materials import DEFAULT_MATERIAL
from affordance_core.rows import N_TRIALS, failed_row, method_params
from affordance_core.task import DEFAULT_TASK, get_task
from affordance_core.tools import BUILTIN_TOOLS
from affordance_core.variants import design_variants
from flows.configure import configure
from storage.dataset import (aside_path, claim_bases, dataset_path, default_dataset, failed_path, read_dataset,
                             require_task, require_trials, set_aside_rows, stored_variants_of, upgrade_layout,
                             use_version, write_batch)
from tasks.simulate import SLOW_TASK_VARIANT_TIMEOUT_S, build_base, carry_over, simulate_variant

configure()  # before a server starts: task-run events in batches (see flows.configure)

BATCH_ROWS = 32
"""Rows per batch file, at most (default); a batch is also written once BATCH_S has passed."""
BATCH_S = 20.0


@dataclass(frozen=True)
class GenerateSummary:
    """What a generate run did, into which dataset and for which task: variants designed, skipped as already
    stored, carried over from an earlier version of their base with their trials (``rows.carried_row``),
    simulated, served from the task cache, failed after their retries; trials simulated per second
    of wall time; the dataset's folder and the folder that keeps failed variants with their errors."""

    dataset: str
    task: str
    path: str
    designed: int
    stored: int
    carried: int
    done: int
    cached: int
    failed: int
    seconds: float
    trials_per_s: float
    failed_path: str

    def to_dict(self) -> dict:
        return asdict(self)


def task_runner(runner: str = "threads", dask_address: str | None = None, workers: int | None = None):
    """A thread pool of ``workers`` (default: the cores), or a Dask runner (an address, else a local cluster)."""
    workers = workers or os.cpu_count() or 1
    if runner == "threads":
        return ThreadPoolTaskRunner(max_workers=workers)
    if runner == "dask":
        from prefect_dask import DaskTaskRunner

        if dask_address:
            return DaskTaskRunner(address=dask_address)
        return DaskTaskRunner(cluster_kwargs={"n_workers": workers, "threads_per_worker": 1, "processes": True,
                                              "dashboard_address": None})
    raise ValueError(f"runner is 'threads' or 'dask', got {runner!r}")


def _cancel(jobs) -> None:
    """Cancel the tasks that have not started (a thread pool's queue, a Dask cluster's pending work)."""
    for future in jobs:
        wrapped = getattr(future, "wrapped_future", None)
        if wrapped is not None:
            try:
                wrapped.cancel()  # a finished one stays finished
            except Exception:  # a cluster already gone: nothing left to cancel there
                pass


def base_mass(spec: str, masses: dict[str, float]) -> float | None:
    """The measured mass (kg) ``masses`` gives a base, by its file stem in lower case, else None."""
    return masses.get(Path(spec).stem.lower())


def _set_aside_of(spec: str, dataset: str, base: str, store: str | None, ids: set[str]) -> list[dict]:
    """The set-aside rows of ``base`` among ``ids``, which ``carry_over`` may bring up to date; none, with a
    warning, where a set-aside file cannot be read (those variants are simulated)."""
    try:
        table = set_aside_rows(dataset, base, store)
    except ToolInputError as err:
        get_run_logger().warning("%s: its rows of earlier versions are not carried over: %s", spec, err)
        return []
    return [row for row in table.to_pylist() if row["variant_id"] in ids]


def _artifact_key(dataset: str) -> str:
    return "dataset-" + re.sub(r"[^a-z0-9-]+", "-", dataset.lower()).strip("-")


@flow(name="simulate-variants", log_prints=False)
def _simulate(base_tools: list[str], method: str, n: int, steps: int, seed: int, dataset: str, store: str | None,
              grasp_label: int | None, action_label: int | None, material: str | None, n_points: int,
              n_trials: int, batch_rows: int, masses: dict[str, float] | None, task: str) -> GenerateSummary:
    logger = get_run_logger()
    started = time.perf_counter()
    params = method_params(method, steps=steps, n=n, seed=seed)
    masses = masses or {}
    futures = []
    for spec in base_tools:
        mass_kg = base_mass(spec, masses)
        if masses and mass_kg is None and spec.lower() not in BUILTIN_TOOLS:
            logger.warning("%s: no measured mass in the masses given; its mass is guessed from the volume its "
                           "scan encloses times %s's density", spec, material or DEFAULT_MATERIAL)
        futures.append(build_base.submit(spec, grasp_label, action_label, None if mass_kg else material, n_points,
                                         mass_kg, task))
    bases = [future.result() for future in futures]
    names = [base.model.name for base in bases]
    with claim_bases(dataset, names, store, on_wait=lambda name: logger.info(
            "%s: another run is generating it into dataset %s; waiting for it to finish", name, dataset)):
        return _simulate_claimed(base_tools, bases, method, n, steps, seed, dataset, store, n_trials, batch_rows,
                                 params, started, task)


def _simulate_claimed(base_tools: list[str], bases: list, method: str, n: int, steps: int, seed: int, dataset: str,
                      store: str | None, n_trials: int, batch_rows: int, params: str,
                      started: float, task: str) -> GenerateSummary:
    """The rest of a run, its base tools claimed: what is stored is read only now, so a run that waited
    for another finds that one's rows."""
    logger = get_run_logger()
    if upgrade_layout(dataset, store):
        logger.info("dataset %s: rewritten in the current layout and schema (files of the old layout kept in %s)",
                    dataset, aside_path(dataset, store) / "legacy")
    for spec, base in zip(base_tools, bases):
        if use_version(dataset, base.model.name, base.key, store):
            logger.warning("%s: the dataset held rows of another version of this base tool (its file, labels, "
                           "mass, the simulator or the feature formulas changed): they are set aside, and this "
                           "version's rows are the dataset's", spec)
    held = read_dataset(dataset, store)  # read once: what is done
    require_trials(held, n_trials, dataset_path(dataset, store))
    stored = stored_variants_of(held)
    designed = skipped = 0
    todos = []  # (spec, base, its pickle, its variants not stored)
    for spec, base in zip(base_tools, bases):
        variants = design_variants(base.model, base.model.name, method, n=n, steps=steps, seed=seed, task=task)
        todo = [v for v in variants if stored.get(v.variant_id) != base.key]
        designed, skipped = designed + len(variants), skipped + len(variants) - len(todo)
        logger.info("%s: %d %s variants for %s, %d already stored", spec, len(variants), method, task,
                    len(variants) - len(todo))
        todos.append((spec, base, base.model_pickle, todo))  # pickled once per base; each task gets the same bytes
    carried_ids = _carry_over(todos, dataset, store, task, n_trials)
    simulate = simulate_variant if task == DEFAULT_TASK else simulate_variant.with_options(
        timeout_seconds=SLOW_TASK_VARIANT_TIMEOUT_S)
    jobs = {simulate.submit(model_pickle, base.key, v, params, n_trials): (v, base.key)
            for _, base, model_pickle, todo in todos for v in todo if v.variant_id not in carried_ids}
    done, cached, failed = _collect(jobs, dataset, store, params, batch_rows, started)
    seconds = time.perf_counter() - started
    summary = GenerateSummary(dataset=dataset, task=task, path=str(dataset_path(dataset, store)), designed=designed,
                              stored=skipped, carried=len(carried_ids), done=done, cached=cached, failed=failed,
                              seconds=seconds, trials_per_s=(done - cached) * n_trials / seconds,
                              failed_path=str(failed_path(dataset, store)))
    create_table_artifact([summary.to_dict()], key=_artifact_key(dataset),
                          description=f"generate {method} of {', '.join(base_tools)} for {task}")
    logger.info("summary: %s", summary.to_dict())
    return summary


def _carry_over(todos: list, dataset: str, store: str | None, task: str, n_trials: int) -> set[str]:
    """Before any simulation, the variants to do whose set-aside rows of an earlier version are carried
    over (``carry_over``) and written: their ids, not to be simulated again."""
    carries = []
    for spec, base, model_pickle, todo in todos:
        older = _set_aside_of(spec, dataset, base.model.name, store, {v.variant_id for v in todo}) if todo else []
        if older:
            carries.append((spec, carry_over.submit(model_pickle, base.key, base.model.name, older, task, n_trials)))
    carried_ids = set()
    try:
        for spec, future in carries:
            carried = future.result()
            write_batch(carried, dataset, store)
            carried_ids |= {row["variant_id"] for row in carried}
            get_run_logger().info("%s: %d rows of an earlier version of its features carried over with their "
                                  "trials", spec, len(carried))
    except (KeyboardInterrupt, TerminationSignal):  # what was carried is written; nothing was simulated
        _cancel([future for _, future in carries])
        raise
    return carried_ids


def _collect(jobs: dict, dataset: str, store: str | None, params: str, batch_rows: int,
             started: float) -> tuple[int, int, int]:
    """The simulations ``jobs`` (future -> (variant, base key)) written in batches as they finish, a failed
    one as its failed row; how many were done, taken from the task cache, and failed."""
    logger = get_run_logger()
    progress = create_progress_artifact(0.0, key=_artifact_key(dataset) + "-progress",
                                        description=f"variants of dataset {dataset} simulated")
    done = cached = failed = 0
    batch, last_write = [], time.perf_counter()

    def flush() -> None:
        nonlocal batch, last_write
        write_batch(batch, dataset, store)
        batch, last_write = [], time.perf_counter()
        finished = done + failed
        update_progress_artifact(progress, 100.0 * finished / max(1, len(jobs)))
        logger.info("progress: %d/%d variants (%d failed, %d cached), %.1f variants/s", finished, len(jobs),
                    failed, cached, finished / max(1e-9, time.perf_counter() - started))

    try:
        for future in as_completed(list(jobs)):
            variant, key = jobs[future]
            try:
                # stamped on arrival: a result from the task cache carries its first run's time, and the newest
                # rows name the base version a dataset holds
                row = {**future.result(), "created_at": datetime.now(timezone.utc)}
            except Exception as err:  # the task's final failure, after its retries: recorded, never fatal
                failed += 1
                batch.append(failed_row(variant, key, params, f"{type(err).__name__}: {err}"))
                logger.warning("variant %s failed: %s", variant.variant_id, err)
            else:
                done += 1
                cached += future.state.name == "Cached"
                batch.append(row)
            if len(batch) >= batch_rows or time.perf_counter() - last_write >= BATCH_S:
                flush()
    except (KeyboardInterrupt, TerminationSignal):  # Ctrl-C, SIGTERM: keep what finished, start nothing more
        _cancel(jobs)
        write_batch(batch, dataset, store)
        logger.warning("interrupted: %d variants written this run, %d not simulated; a rerun completes the "
                       "dataset", done + failed, len(jobs) - done - failed)
        raise
    if batch or not jobs:
        flush()
    return done, cached, failed


@flow(name="generate-dataset", log_prints=False)
def generate_dataset(base_tools: list[str], method: Literal["sweep", "sobol", "local"] = "sweep", n: int = 256,
                     dataset: str | None = None, store: str | None = None,
                     runner: Literal["threads", "dask"] = "threads", dask_address: str | None = None,
                     steps: int = 18, seed: int = 0, grasp_label: int | None = None,
                     action_label: int | None = None, material: str | None = None, n_points: int = BASE_POINTS,
                     n_trials: int = N_TRIALS, workers: int | None = None,
                     batch_rows: int = BATCH_ROWS, masses: dict[str, float] | None = None,
                     task: str = DEFAULT_TASK) -> GenerateSummary:
    """Simulate every variant of ``base_tools`` (built-in names or labelled files) for ``task`` into
    ``dataset`` (default: ``storage.dataset.default_dataset(task)``; a dataset holds one task's rows).

    ``method``: ``sweep`` (``steps`` each way per entry) or ``sobol`` (``n``
    vectors, ``seed``, plus the base itself). Labels and ``material`` apply to
    tool files; a file without labels is segmented and held by its most
    plausible pair. ``masses`` maps tool file stems (any case) to measured
    masses in kg, which set those bases' density. The store
    root is ``store``, else ``$AFFORDANCE_HOME``, else ``~/.affordance``.
    Results are written every ``batch_rows`` variants (or ``BATCH_S`` seconds).
    """
    get_task(task)  # so do an unknown task, a bad dataset name and a dataset of another task
    dataset = dataset or default_dataset(task)
    require_task(dataset, task, store)
    return _simulate.with_options(task_runner=task_runner(runner, dask_address, workers))(
        base_tools, method, n, steps, seed, dataset, store, grasp_label, action_label, material, n_points, n_trials,
        batch_rows, masses, task)

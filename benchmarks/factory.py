"""The data factory end to end: Prefect's generate_dataset vs the same functions in a plain thread pool.

One process; Prefect's home is a temporary folder, its ephemeral server is
started by a warm-up flow and timed apart. ``--repeats R`` (default 3)
interleaved pairs: (1) a plain ``ThreadPoolExecutor`` of the same size over
``affordance_core.rows.variant_row``; (2) the flow into a fresh dataset with an
empty task cache (the cache key is the task's inputs and source, its records
live in result storage, so each repeat gets a fresh
``PREFECT_LOCAL_STORAGE_PATH``). Then once each: (3) the flow into a new
dataset, served from the last repeat's task cache; (4) the flow into the last
repeat's dataset again, served from the store.

Wall time (s) is from the call to its return. CPU time (s) is this process's
user+sys (``getrusage``) plus the ephemeral server's (``psutil``: it is a
child process, reaped only at exit), counted from the call until the server
has gone idle after it: the server records a run's task-run events behind
it; "drain" is how long that took after the return (s). Every run starts on
an idle server. Overhead is a run over its repeat's plain run; the median
rows compare the medians.

    PYTHONPATH=. .venv/bin/python benchmarks/factory.py              # the default dataset
    PYTHONPATH=. .venv/bin/python benchmarks/factory.py --limit 20   # a quick look

``--runners`` compares task runners instead: the flow on the thread pool
(``--workers`` threads) and on Dask clusters of N worker processes of one
thread each (``dask1``, ``dask2``, ...), each cluster started and its workers'
imports warmed before the clock starts (start time shown apart), each run into
a fresh dataset with an empty task cache, ``--repeats`` times in turn:

    PYTHONPATH=. .venv/bin/python benchmarks/factory.py --runners threads,dask1,dask2 --limit 40 --repeats 2
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import psutil

from flows.server import STARTUP_TIMEOUT_S

IDLE_TICK_S = 0.5
IDLE_CPU_S = 0.05
"""A tick in which the server uses less CPU than this (s) is quiet; its periodic services use ~0.03 s/s."""
IDLE_QUIET_S = 6.0
"""Quiet this long is idle: longer than the server's flush interval for batched task-run events (5 s)."""
IDLE_WAIT_MAX_S = 120.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", action="append", help="base tools (default: hammer and pencil)")
    parser.add_argument("--steps", type=int, default=18, help="sweep steps each way per entry")
    parser.add_argument("--limit", type=int, help="only the first LIMIT variants of each base")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--repeats", type=int, default=3, help="interleaved plain and Prefect runs")
    parser.add_argument("--runners", help="compare task runners instead: threads,dask1,dask2 (dask<N>: N worker "
                                          "processes)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    bases = args.base or ["hammer", "pencil"]
    work = tempfile.mkdtemp(prefix="factory-bench-")
    os.environ["PREFECT_HOME"] = os.path.join(work, "prefect")
    os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
    # A fresh home migrates its database on the first start: on a busy 2-core machine that outlasts
    # Prefect's 20 s default, so allow what the CLI's own server does.
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", str(STARTUP_TIMEOUT_S))
    os.environ.setdefault("PREFECT_SERVER_LOGGING_LEVEL", "CRITICAL")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")

    from prefect import flow
    from prefect.settings import PREFECT_LOCAL_STORAGE_PATH, temporary_settings

    import flows.generate as generate
    from affordance_core.assembly import base_model
    from affordance_core.rows import base_key, failed_row, method_params, variant_row

    if args.limit:
        design = generate.design_variants
        generate.design_variants = lambda *a, **kw: design(*a, **kw)[: args.limit]
    if args.runners:
        return compare_runners(args, bases, work)

    @flow
    def warm_up() -> None:
        pass

    t = time.perf_counter()
    warm_up()
    server_s = time.perf_counter() - t
    server = psutil.Process().children(recursive=True)  # the ephemeral server, and nothing else yet

    def cpu_s() -> tuple[float, float]:
        """CPU seconds so far: this process's, the server's."""
        own = resource.getrusage(resource.RUSAGE_SELF)
        return own.ru_utime + own.ru_stime, sum(p.cpu_times().user + p.cpu_times().system for p in server)

    def settle() -> float:
        """Wait until the server is idle; returns the seconds it was still busy."""
        started = busy = time.perf_counter()
        before = cpu_s()[1]
        while time.perf_counter() - busy < IDLE_QUIET_S and time.perf_counter() - started < IDLE_WAIT_MAX_S:
            time.sleep(IDLE_TICK_S)
            now = cpu_s()[1]
            if now - before >= IDLE_CPU_S:
                busy = time.perf_counter()
            before = now
        return busy - started

    def measured(run) -> dict:
        """Wall, CPU (own + server) and server CPU seconds of ``run()``, and the server's drain after it; the
        server is idle before (the previous run waited for it) and after."""
        own0, server0 = cpu_s()
        t = time.perf_counter()
        out = run()
        wall = time.perf_counter() - t
        drain = settle()
        own1, server1 = cpu_s()
        return {"wall": wall, "cpu": own1 - own0 + server1 - server0, "server": server1 - server0,
                "drain": drain, "out": out}

    params = method_params("sweep", steps=args.steps)

    def plain() -> list[dict]:
        jobs = []
        for spec in bases:
            model = base_model(spec)
            key = base_key(model)
            jobs += [(model, key, v) for v in generate.design_variants(model, model.name, "sweep", n=0,
                                                                         steps=args.steps, seed=0)]

        def one(job):  # as the flow does: a failure is a row with its error
            try:
                return variant_row(*job, params)
            except Exception as err:
                return failed_row(job[2], job[1], params, f"{type(err).__name__}: {err}")

        with ThreadPoolExecutor(args.workers) as pool:
            return list(pool.map(one, jobs))

    store = os.path.join(work, "store")

    def in_flow(dataset: str, results: str):
        def run():
            with temporary_settings({PREFECT_LOCAL_STORAGE_PATH: results}):
                return generate.generate_dataset(bases, steps=args.steps, dataset=dataset, store=store,
                                                 workers=args.workers)
        return run

    settle()
    pairs = []
    for i in range(1, args.repeats + 1):
        results = os.path.join(work, f"results-{i}")
        pairs.append((measured(plain), measured(in_flow(f"bench-{i}", results))))
    last = f"bench-{args.repeats}"
    cached = measured(in_flow("bench-cached", results))
    stored = measured(in_flow(last, results))

    rows = pairs[0][0]["out"]
    n = len(rows)
    trials = sum(len(r["trial_outcomes"]) for r in rows if r["error"] is None)
    print(f"{n} variants of {', '.join(bases)} ({trials} trials), {args.workers} workers, {args.repeats} "
          f"interleaved repeats; ephemeral server start {server_s:.1f} s\n")
    print("| run | wall s | CPU s | server CPU s | drain s | variants/s | trials/s | vs plain, wall | "
          "vs plain, CPU |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")

    def line(label, m, ref=None, note=""):
        vs = (f"{100 * (m['wall'] / ref['wall'] - 1):+.0f}% | {100 * (m['cpu'] / ref['cpu'] - 1):+.0f}%"
              if ref else " | ")
        print(f"| {label} | {m['wall']:.1f} | {m['cpu']:.1f} | {m['server']:.1f} | {m['drain']:.1f} | "
              f"{n / m['wall']:.1f} | {trials / m['wall']:.0f} | {vs} | {note}")

    def summary_note(m) -> str:
        s = m["out"]
        return f"(done {s.done}, cached {s.cached}, stored {s.stored}, failed {s.failed})"

    for i, (p, f) in enumerate(pairs, 1):
        line(f"plain thread pool, repeat {i}", p, note=f"(failed {sum(r['error'] is not None for r in p['out'])})")
        line(f"Prefect, empty task cache, repeat {i}", f, p, summary_note(f))
    medians = [{k: statistics.median(pair[j][k] for pair in pairs) for k in ("wall", "cpu", "server", "drain")}
               for j in (0, 1)]
    line(f"plain thread pool, median of {args.repeats}", medians[0])
    line(f"Prefect, empty task cache, median of {args.repeats}", medians[1], medians[0])
    line("Prefect, a new dataset served from the task cache", cached, note=summary_note(cached))
    line("Prefect, the same dataset again (all rows stored)", stored, note=summary_note(stored))


def _warm() -> None:
    """One variant of the hammer: the imports (MuJoCo, open3d, torch) and first-use costs a process pays once."""
    from affordance_core.assembly import base_model
    from affordance_core.variants import sweep
    from affordance_core.rows import base_key, method_params, variant_row

    model = base_model("hammer")
    variant_row(model, base_key(model), sweep(model, model.name, steps=1)[1], method_params("sweep", steps=1))


def compare_runners(args, bases: list[str], work: str) -> None:
    """Trials/s of the flow on each runner of ``args.runners``, repeated in turn; Dask clusters start first."""
    from distributed import Client, LocalCluster
    from prefect.settings import PREFECT_LOCAL_STORAGE_PATH, temporary_settings

    import flows.generate as generate
    from flows.server import prefect_api

    runners = args.runners.split(",")
    for runner in runners:
        if runner != "threads" and not re.fullmatch(r"dask[1-9][0-9]*", runner):
            raise SystemExit(f"--runners: threads or dask<N>, got {runner!r}")
    clusters, started_s = {}, {}
    _warm()
    with prefect_api():
        for runner in runners:
            if runner.startswith("dask"):
                t = time.perf_counter()
                cluster = LocalCluster(n_workers=int(runner[4:]), threads_per_worker=1, processes=True,
                                       dashboard_address=None)
                with Client(cluster) as client:
                    client.run(_warm)  # on every worker
                clusters[runner], started_s[runner] = cluster, time.perf_counter() - t
        results = {runner: [] for runner in runners}
        for i in range(1, args.repeats + 1):
            for runner in runners:
                kwargs = ({"workers": args.workers} if runner == "threads" else
                          {"runner": "dask", "dask_address": clusters[runner].scheduler_address})
                with temporary_settings({PREFECT_LOCAL_STORAGE_PATH: os.path.join(work, f"results-{runner}-{i}")}):
                    t = time.perf_counter()
                    summary = generate.generate_dataset(bases, steps=args.steps, dataset=f"{runner}-{i}",
                                                        store=os.path.join(work, "store"), **kwargs)
                    wall = time.perf_counter() - t
                assert summary.cached == 0 and summary.stored == 0, summary
                results[runner].append((wall, summary))
        for cluster in clusters.values():
            cluster.close()
    n = results[runners[0]][0][1].designed
    print(f"{n} variants of {', '.join(bases)} ({n * 10} trials) per run, {args.repeats} repeats in turn; "
          f"{os.cpu_count()} cores\n")
    print("| runner | workers | cluster start s | wall s, repeats | failed | trials/s, repeats | trials/s, median |")
    print("|---|---:|---:|---|---:|---|---:|")
    for runner in runners:
        walls = [w for w, _ in results[runner]]
        rates = [s.done * 10 / w for w, s in results[runner]]
        workers = args.workers if runner == "threads" else int(runner[4:])
        start = f"{started_s[runner]:.1f}" if runner in started_s else "-"
        print(f"| {'threads' if runner == 'threads' else 'Dask, processes'} | {workers} | {start} | "
              f"{' / '.join(f'{w:.1f}' for w in walls)} | {sum(s.failed for _, s in results[runner])} | "
              f"{' / '.join(f'{r:.0f}' for r in rates)} | {statistics.median(rates):.0f} |")


if __name__ == "__main__":
    main()

"""The data factory end to end: Prefect's generate_dataset vs the same functions in a plain thread pool.

One process, one run each, in this order: (1) a plain ``ThreadPoolExecutor``
of the same size over ``tasks.simulate.variant_row``; (2) the flow into a
fresh store with an empty task cache; (3) the flow into a second dataset,
served from the task cache; (4) the flow into the first dataset again,
served from the store. Prefect's home is a temporary folder; the ephemeral
server is started by a warm-up flow and timed apart.

    PYTHONPATH=. .venv/bin/python benchmarks/factory.py              # the default dataset
    PYTHONPATH=. .venv/bin/python benchmarks/factory.py --limit 20   # a quick look
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", action="append", help="base tools (default: hammer and pencil)")
    parser.add_argument("--steps", type=int, default=18, help="sweep steps each way per entry")
    parser.add_argument("--limit", type=int, help="only the first LIMIT variants of each base")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    bases = args.base or ["hammer", "pencil"]
    work = tempfile.mkdtemp(prefix="factory-bench-")
    os.environ["PREFECT_HOME"] = os.path.join(work, "prefect")
    os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
    os.environ.setdefault("PREFECT_SERVER_LOGGING_LEVEL", "CRITICAL")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")

    from prefect import flow

    import flows.generate as generate
    from affordance_core.variants import base_model
    from tasks.simulate import failed_row, method_params, variant_row

    if args.limit:
        design = generate.design_variants
        generate.design_variants = lambda *a, **kw: design(*a, **kw)[: args.limit]

    started = time.perf_counter()
    jobs = []
    for spec in bases:
        model = base_model(spec)
        jobs += [(model, v) for v in generate.design_variants(model, model.name, "sweep", n=0, steps=args.steps,
                                                                seed=0)]
    params = method_params("sweep", steps=args.steps)

    def one(job):  # as the flow does: a failure is a row with its error
        try:
            return variant_row(job[0], job[1], params)
        except Exception as err:
            return failed_row(job[1], params, f"{type(err).__name__}: {err}")

    with ThreadPoolExecutor(args.workers) as pool:
        results = list(pool.map(one, jobs))
    plain_s = time.perf_counter() - started
    trials = sum(len(r["trial_depths_m"]) for r in results if r["error"] is None)
    plain_failed = sum(r["error"] is not None for r in results)

    @flow
    def warm_up() -> None:
        pass

    t = time.perf_counter()
    warm_up()
    server_s = time.perf_counter() - t

    store = os.path.join(work, "store")
    runs = {}
    for label, dataset in (("prefect, empty cache", "bench"), ("prefect, task cache", "bench-copy"),
                           ("prefect, stored rows", "bench")):
        t = time.perf_counter()
        summary = generate.generate_dataset(bases, steps=args.steps, dataset=dataset, store=store,
                                            workers=args.workers)
        runs[label] = (time.perf_counter() - t, summary)

    print(f"{len(jobs)} variants of {', '.join(bases)} ({trials} trials), {args.workers} workers; "
          f"ephemeral server start {server_s:.1f} s\n")
    print("| run | s | variants/s | trials/s | vs plain |")
    print("|---|---:|---:|---:|---:|")
    print(f"| plain thread pool | {plain_s:.1f} | {len(jobs) / plain_s:.1f} | {trials / plain_s:.0f} | | "
          f"(failed {plain_failed})")
    for label, (seconds, summary) in runs.items():
        print(f"| {label} | {seconds:.1f} | {len(jobs) / seconds:.1f} | {trials / seconds:.0f} | "
              f"{100 * (seconds / plain_s - 1):+.0f}% | (done {summary.done}, cached {summary.cached}, "
              f"stored {summary.stored}, failed {summary.failed})")


if __name__ == "__main__":
    main()

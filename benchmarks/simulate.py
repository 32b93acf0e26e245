"""Benchmark a task's simulator: trials per second on one core and on several.

Each repeat runs ``--trials`` randomised trials of ``--task`` (hammering by
default) with each of ``--tools`` (built-ins; the hammer, pencil and frying pan by default), on one thread,
on a pool of ``--workers`` threads (MuJoCo releases the GIL inside
``mj_step``; every trial steps its own copy of the model) and on as many
forked processes. Scene building is timed apart. Reported: median trials per
second over ``--repeats``, as a markdown table, and the score (the task's aggregate) of each
tool.

    PYTHONPATH=. python benchmarks/simulate.py --trials 40 --repeats 3 --workers 2
    PYTHONPATH=. python benchmarks/simulate.py --task scooping_grains --trials 4 --repeats 3 --workers 2
    PYTHONPATH=. python benchmarks/simulate.py --task lifting_pancake --tools spatula,pencil,fryingpan --trials 6 --repeats 3
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ThreadPoolExecutor  # noqa: E402

from affordance_core.model import build_tool_model  # noqa: E402
from affordance_core.task import DEFAULT_TASK, TASK_MODULES, Task, get_task  # noqa: E402
from affordance_core.tools import BUILTIN_TOOLS  # noqa: E402
from affordance_core.trials import TRIAL_STATUSES  # noqa: E402

TOOLS = ("hammer", "pencil", "fryingpan")


def built_in_model(name: str):
    tool = BUILTIN_TOOLS[name]
    return build_tool_model(tool.cloud(n_points=20_000), {p.label: p.superquadric for p in tool.parts},
                            tool.grasp_label, tool.action_label, mass_kg=tool.mass_kg)


_JOBS: list = []  # forked worker processes inherit the task and scenes through this, nothing is pickled


def _run_job(index: int) -> float:
    task, scene, setup = _JOBS[index]
    return task.run_trial(scene, setup).outcome


def trials_per_second(task: Task, jobs, workers: int, kind: str) -> float:
    start = time.perf_counter()
    if workers == 1:
        for scene, setup in jobs:
            task.run_trial(scene, setup)
    elif kind == "threads":
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(lambda job: task.run_trial(*job), jobs))
    else:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            pool.map(_run_job, range(len(jobs)), chunksize=max(1, len(jobs) // (4 * workers)))
    return len(jobs) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=list(TASK_MODULES), default=DEFAULT_TASK)
    parser.add_argument("--trials", type=int, default=40, help="trials per tool per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tools", default=",".join(TOOLS), help="built-in tools, comma-separated")
    args = parser.parse_args()
    tools = tuple(args.tools.split(","))
    unknown = sorted(set(tools) - set(BUILTIN_TOOLS))
    if unknown:
        parser.error(f"unknown built-in tool(s) {', '.join(unknown)} (built-ins: {', '.join(BUILTIN_TOOLS)})")

    task = get_task(args.task)
    models = {name: built_in_model(name) for name in tools}
    start = time.perf_counter()
    scenes = {name: task.build_scene(model) for name, model in models.items()}
    build_ms = (time.perf_counter() - start) / len(scenes) * 1000.0
    jobs = [(scenes[name], task.trial_setup(f"bench-{name}", i, scenes[name].params))
            for name in tools for i in range(args.trials)]
    _JOBS[:] = [(task, *job) for job in jobs]
    rates = {(1, "one thread"): [], (args.workers, "threads"): [], (args.workers, "processes"): []}
    for _ in range(args.repeats):
        for workers, kind in rates:
            rates[workers, kind].append(trials_per_second(task, jobs, workers, kind))

    print(f"{task.name}: {len(jobs)} trials a repeat ({args.trials} each of {', '.join(tools)}), "
          f"median of {args.repeats} repeats; scene build {build_ms:.1f} ms a tool\n")
    print("| cores | how | trials/s | ms/trial per core |")
    print("|---:|---|---:|---:|")
    for (workers, kind), values in rates.items():
        rate = statistics.median(values)
        print(f"| {workers} | {kind} | {rate:.3g} | {1000.0 * workers / rate:.1f} |")
    shown = task.outcome if task.display[1] in task.outcome else f"{task.outcome} ({task.display[1]})"
    print(f"\n| tool | {task.aggregate} {shown} | category | statuses |")
    print("|---|---:|---:|---|")
    for name in tools:
        result = task.simulate(models[name], 10, seed=f"builtin-{name}", scene=scenes[name])
        statuses = ", ".join(f"{s} {result.statuses.count(s)}" for s in TRIAL_STATUSES if s in result.statuses)
        print(f"| {name} | {task.number(result.score)} | {result.category} | {statuses} |")


if __name__ == "__main__":
    main()

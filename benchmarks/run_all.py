"""Every benchmark behind docs/benchmarks.md, in one run: each documented command, its output kept.

Runs the commands below in a store of its own (``AFFORDANCE_HOME=<out>/store``:
the ToolWeb study's datasets and fold ensembles, which the MB+IM benchmarks
read), writing each command's output to ``<out>/<name>.txt`` and a manifest
(date, machine, commit, seconds, exit status and what ran beside it, per
benchmark) to ``<out>/manifest.json``; then a report, ``<out>/benchmarks.md``:
the machine and date once, and per benchmark its command and its own markdown
output. A timed benchmark (its figures are seconds) runs alone; the others
that keep one core busy run two side by side on 2 cores (``--jobs 1``: one
after another). A rerun skips the benchmarks the manifest already has
(``--again`` runs them anew), so an interrupted run resumes. The stores are
not kept with the outputs (``.gitignore``): a benchmark that reads the
study's store is not run where the store is gone (run the study ``--again``).
About 11 hours one after another on this project's 2-core machine, 9 with
two side by side; ``--list`` gives each benchmark's estimate, ``--only`` a
subset.

    PYTHONPATH=. .venv/bin/python benchmarks/run_all.py --out benchmarks/runs/2026-12-19
    PYTHONPATH=. .venv/bin/python benchmarks/run_all.py --list
    PYTHONPATH=. .venv/bin/python benchmarks/run_all.py --out /tmp/run --only simulate,startup
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_PROGRESS = re.compile(r"^\S+\s{2,}")  # a per-item line: a name, then columns
PY = ".venv/bin/python"


@dataclass(frozen=True)
class Benchmark:
    """One documented benchmark: a name, the heading it goes under, its shell command, minutes it takes."""

    name: str
    title: str
    command: str
    minutes: float
    cores: int = 2  # the processes it keeps busy: 1 may run beside another 1 (``--jobs``)
    timed: bool = False  # its figures are seconds: it runs with nothing beside it
    needs: tuple[str, ...] = ()  # benchmarks whose outputs it reads (the study's store, earlier JSON)
    keeps: str | None = None  # a folder under the run's, not committed, that benchmarks needing this one read


BENCHMARKS = (
    Benchmark("simulate", "Simulation", f"{PY} benchmarks/simulate.py --trials 40 --repeats 3 --workers 2", 3,
              timed=True),
    Benchmark("simulate_scooping", "Simulation: scooping grains",
              f"{PY} benchmarks/simulate.py --task scooping_grains --trials 4 --repeats 3 --workers 2", 12, timed=True),
    Benchmark("simulate_lifting", "Simulation: lifting a pancake",
              f"{PY} benchmarks/simulate.py --task lifting_pancake --tools spatula,pencil,fryingpan --trials 6 "
              "--repeats 3 --workers 2", 4, timed=True),
    Benchmark("factory", "The data factory", f"{PY} benchmarks/factory.py --repeats 1", 4, timed=True),
    Benchmark("runners", "Task runners: threads and Dask",
              f"{PY} benchmarks/factory.py --runners threads,dask1,dask2 --limit 40 --repeats 2", 5, timed=True),
    Benchmark("fitting", "Superquadric recovery",
              f"OMP_NUM_THREADS=1 {PY} benchmarks/fit_superquadrics.py --n-shapes 60 --seed 0", 5, cores=1, timed=True),
    Benchmark("mass", "A mass to trust", f"{PY} benchmarks/mass.py --old --out {{out}}/mass.json", 5, cores=1),
    Benchmark("openings", "Variants that keep their openings",
              f"{PY} benchmarks/openings.py --out {{out}}/openings.json", 1, cores=1),
    Benchmark("calibration", "Calibration of the simulator (leave-one-family-out on ToolWeb)",
              f"{PY} benchmarks/calibration.py --frictions 300,450,650,900 --torques 49 --speeds 15,20,27,36 "
              "--out {out}/calibration.md", 15),
    Benchmark("calibration_pairs4", "Calibration of the simulator, the deepest of 4 pairs",
              f"{PY} benchmarks/calibration.py --pairs 4 --frictions 300,450,650 --torques 49 --speeds 20,27,36 "
              "--out {out}/calibration_pairs4.md", 8),
    Benchmark("calibration_scooping", "Calibration of scooping grains (leave-one-family-out on ToolWeb)",
              f"{PY} benchmarks/task_calibration.py --task scooping_grains --outside-panel 2 "
              "--out {out}/scooping_calibration.json", 70),
    Benchmark("scooping_world", "Scooping: how the counts depend on the world",
              f"{PY} benchmarks/scooping_world.py --out {{out}}/scooping_world.json", 45),
    Benchmark("scooping_world_deep", "Scooping: the shipped box beside version 6's, three grains deep",
              f"{PY} benchmarks/scooping_world.py --out {{out}}/scooping_world_deep.json --worlds 0,7", 12),
    Benchmark("calibration_lifting", "Calibration of lifting a pancake (leave-one-family-out on ToolWeb)",
              f"{PY} benchmarks/task_calibration.py --task lifting_pancake --out {{out}}/lifting_calibration.json",
              15),
    Benchmark("inner_walls", "Which parts of a scan mesh show an inner wall",
              f"{PY} benchmarks/inner_walls.py --out {{out}}/inner_walls.json", 4),
    Benchmark("task_scans_lifting", "Lifting on scan meshes: the simulator's category held out by family",
              f"{PY} benchmarks/task_scans.py --task lifting_pancake --presets clean,sl_2v_mesh "
              "--calibration {out}/lifting_calibration.json --out {out}/lifting_scans.json", 15,
              needs=("calibration_lifting",)),
    Benchmark("task_scans_scooping", "Scooping on scan meshes: the simulator's category held out by family",
              f"{PY} benchmarks/task_scans.py --task scooping_grains --presets sl_2v_mesh "
              "--calibration {out}/scooping_calibration.json --out {out}/scooping_scans.json", 75,
              needs=("calibration_scooping",)),
    Benchmark("task_scans_scooping_shipped", "Scooping on scan meshes: bowls, mugs and the ladle as simulate does",
              f"{PY} benchmarks/task_scans.py --task scooping_grains --presets sl_2v_mesh --shipped "
              "--families bowl,mug,ladle --calibration {out}/scooping_calibration.json "
              "--out {out}/scooping_scans_shipped.json", 12, needs=("calibration_scooping",)),
    Benchmark("mbim_lifting", "Lifting: MB+IM against its simulator, held out by family",
              f"{PY} benchmarks/task_predictor.py --task lifting_pancake --store {{out}}/lifting_store --generate "
              "--out {out}/lifting_mbim_folds.json", 35),
    Benchmark("mbim_lifting_local", "Lifting: MB+IM against its simulator, held out by family (variants around "
              "each tool)", f"{PY} benchmarks/task_predictor.py --task lifting_pancake --store "
              "{out}/lifting_local_store --generate --method local --out {out}/lifting_mbim_folds_local.json", 35),
    Benchmark("study_lifting", "Lifting: the ToolWeb evaluation",
              "AFFORDANCE_HOME={out}/lifting_store scripts/task_study.sh lifting_pancake {out}/lifting_report && cat "
              "{out}/lifting_report/report.md", 55, needs=("mbim_lifting",)),
    Benchmark("study_scooping", "Scooping: the ToolWeb evaluation",
              "AFFORDANCE_HOME={out}/scooping_store METHOD=local N=1 TRIALS=3 EVAL_TRIALS=5 STEPS=4 "
              "scripts/task_study.sh scooping_grains {out}/scooping_report && cat {out}/scooping_report/report.md",
              150, keeps="scooping_store"),
    Benchmark("mbim_scooping", "Scooping: MB+IM against its simulator, row by row, with and without the ideal scoop",
              f"{PY} benchmarks/task_predictor.py --task scooping_grains --store {{out}}/scooping_store "
              f"--out {{out}}/scooping_mbim_folds.json && {PY} benchmarks/mbim_inputs.py --task scooping_grains "
              "--dataset scooping_grains --store {out}/scooping_store --out-store {out}/noscoop_store --without "
              f"scoop_grains && {PY} benchmarks/task_predictor.py --task scooping_grains --store {{out}}/noscoop_store "
              "--out {out}/scooping_mbim_folds_noscoop.json", 6, needs=("study_scooping",)),
    Benchmark("segmentation_clean", "Segmentation by family folds: clean clouds",
              f"{PY} benchmarks/segmentation.py --part-costs 0.02,0.03,0.04,0.06,0.08 "
              "--out {out}/segmentation_clean.json", 6, cores=1),
    Benchmark("segmentation_scan", "Segmentation by family folds: scan-like copies (sl_2v_30k)",
              f"{PY} benchmarks/segmentation.py --scan sl_2v_30k --part-costs 0.02,0.03,0.04,0.06,0.08 "
              "--out {out}/segmentation_sl_2v_30k.json", 25, cores=1),
    Benchmark("segmentation_folds", "Segmentation: one cost chosen on clean and scan-like clouds together",
              f"{PY} benchmarks/segmentation.py --joint-folds "
              "{out}/segmentation_clean.json,{out}/segmentation_sl_2v_30k.json", 0.2, cores=1,
              needs=("segmentation_clean", "segmentation_scan")),
    Benchmark("segmentation_sl_2v", "Segmentation by family folds: scans at the camera's own density (sl_2v)",
              f"{PY} benchmarks/segmentation.py --scan sl_2v --part-costs 0.02,0.03,0.04,0.06,0.08 "
              "--out {out}/segmentation_sl_2v.json", 35, cores=1),
    Benchmark("segmentation_folds_sl_2v", "Segmentation: one cost chosen on sl_2v scans, alone and with clean clouds",
              f"{PY} benchmarks/segmentation.py --joint-folds {{out}}/segmentation_sl_2v.json && {PY} "
              "benchmarks/segmentation.py --joint-folds {out}/segmentation_clean.json,{out}/segmentation_sl_2v.json",
              0.2, cores=1, needs=("segmentation_clean", "segmentation_sl_2v")),
    Benchmark("segmentation_mesh", "Segmentation by family folds: scan meshes (sl_2v_mesh)",
              f"{PY} benchmarks/segmentation.py --scan sl_2v_mesh --part-costs 0.02,0.03,0.04,0.06,0.08 "
              "--out {out}/segmentation_sl_2v_mesh.json", 25, cores=1),
    Benchmark("segmentation_folds_mesh", "Segmentation: one cost chosen on scan meshes, alone and with clean clouds",
              f"{PY} benchmarks/segmentation.py --joint-folds {{out}}/segmentation_sl_2v_mesh.json && {PY} "
              "benchmarks/segmentation.py --joint-folds "
              "{out}/segmentation_clean.json,{out}/segmentation_sl_2v_mesh.json", 0.2, cores=1,
              needs=("segmentation_clean", "segmentation_mesh")),
    Benchmark("segmentation_noise", "Segmentation under 1% noise",
              f"{PY} benchmarks/segmentation.py --noise 0.01 --noise-draws 2", 25, cores=1),
    Benchmark("segmentation_builtins", "Segmentation of the built-ins under noise",
              f"{PY} benchmarks/segmentation.py --builtin-noise 6 --builtin-shares 0.0025,0.005,0.0075,0.01", 8,
              cores=1),
    Benchmark("study", "The ToolWeb evaluation",
              "scripts/toolweb_study.sh {out}/toolweb && cat {out}/toolweb/report.md", 40, keeps="store"),
    Benchmark("mbim_cost", "MB+IM learns only a cost: chosen by family folds",
              f"{PY} benchmarks/mbim_inputs.py --store {{store}} --out-store {{out}}/free_store --offset-bounds off "
              f"&& AFFORDANCE_HOME={{out}}/free_store .venv/bin/affordance evaluate --tools ../shared/data/toolweb "
              "--labels ../shared/data/toolweb/groundtruth_hammering_nail.csv --out {out}/free_report "
              f"--predictor MB+IM && {PY} benchmarks/report_choice.py {{out}}/free_report/report.json "
              "{out}/toolweb/report.json", 8, needs=("study",)),
    Benchmark("mbim_stop", "The ideal blow stops where the tool meets the box: chosen by family folds",
              f"{PY} benchmarks/mbim_inputs.py --store {{store}} --out-store {{out}}/nostop_store --without "
              f"box_clearance_m && AFFORDANCE_HOME={{out}}/nostop_store .venv/bin/affordance evaluate --tools "
              "../shared/data/toolweb --labels ../shared/data/toolweb/groundtruth_hammering_nail.csv --out "
              f"{{out}}/nostop_report --predictor MB+IM && {PY} benchmarks/report_choice.py "
              "{out}/toolweb/report.json {out}/nostop_report/report.json && "
              f"{PY} benchmarks/scans.py --presets sl_2v_mesh --simulate --store {{store}} "
              f"--out {{out}}/scans_mbim_folds_mesh.json && {PY} benchmarks/scans.py --rescore "
              f"{{out}}/scans_mbim_folds_mesh.json --store {{out}}/nostop_store "
              f"--out {{out}}/scans_mbim_folds_mesh_nostop.json && {PY} benchmarks/report_choice.py --preset "
              "sl_2v_mesh {out}/scans_mbim_folds_mesh.json {out}/scans_mbim_folds_mesh_nostop.json", 25,
              needs=("study",)),
    Benchmark("mbim_scans", "MB+IM against its simulator, held out by family",
              f"{PY} benchmarks/scans.py --presets clean,sl_2v_30k --simulate --store {{store}} "
              "--out {out}/scans_mbim_folds.json", 30, cores=1, needs=("study",)),
    Benchmark("mbim_share", "A share of MB+IM's learnt cost, chosen by family folds",
              f"{PY} benchmarks/mbim_cost_share.py --store {{store}} {{out}}/scans_mbim_folds.json "
              "{out}/scans_mbim_folds_mesh.json --out {out}/mbim_cost_share.json", 1, cores=1,
              needs=("study", "mbim_scans", "mbim_stop")),
    Benchmark("mbim_scans_noblow", "MB+IM against its simulator, held out by family (without the ideal blow)",
              f"{PY} benchmarks/mbim_inputs.py --store {{store}} --out-store {{out}}/noblow_store "
              f"--without blow_depth_m && {PY} benchmarks/scans.py --rescore {{out}}/scans_mbim_folds.json "
              "--store {out}/noblow_store --out {out}/scans_mbim_folds_noblow.json", 5,
              needs=("study", "mbim_scans")),
    Benchmark("ideal_blow", "The ideal blow against the simulator",
              f"{PY} benchmarks/ideal_blow.py --workers 2 --out {{out}}/ideal_blow.json", 3),
    Benchmark("scans", "Scan-like copies",
              f"{PY} benchmarks/scans.py --shard 0/8 --out {{out}}/scans_s0.json && "
              f"{PY} benchmarks/scans.py --shard 4/8 --out {{out}}/scans_s4.json && "
              f"{PY} benchmarks/scans.py --merge {{out}}/scans_s0.json,{{out}}/scans_s4.json", 60, cores=1,
              needs=("study",)),
    Benchmark("startup", "Start-up and scoring a scan",
              f"{PY} benchmarks/predictors.py --no-training --scan sl_2v_30k --tools 12 --repeats 3", 2, timed=True,
              needs=("study",)),
    Benchmark("training", "Training the predictors",
              f"AFFORDANCE_HOME={{store}} {PY} benchmarks/predictors.py --dataset broad --repeats 3 --tools 12", 10,
              timed=True, needs=("study",)),
)
"""In the order they run unless ``--only`` says another: the study builds the store the MB+IM benchmarks, the
scan copies' and the start-up and training times read (``needs``)."""


def machine(out: Path | None = None) -> dict:
    """What ran it: host, CPU model, its SIMD flags and cores, memory, Python, the commit and whether the tree
    was as committed, the run's own folder (``out``) and the venv aside."""
    def first(path: str, key: str) -> str:
        try:
            for line in Path(path).read_text().splitlines():
                if line.startswith(key):
                    return line.split(":", 1)[1].strip()
        except OSError:
            pass
        return "unknown"

    # Chaotic trials (scooping's grains) move with the rounding, which numpy's kernels pick by these.
    flags = set(first("/proc/cpuinfo", "flags").split())
    return {"host": platform.node(), "cpu": first("/proc/cpuinfo", "model name"), "cores": os.cpu_count(),
            "simd": " ".join(f for f in ("avx2", "fma", "avx512f") if f in flags) or "none",
            "memory": first("/proc/meminfo", "MemTotal"), "python": platform.python_version(), **_commit(out)}


def _commit(out: Path | None) -> dict:
    """The checkout's commit and whether its tree is as committed, ``out`` and ``.venv`` aside."""
    def git(*args: str) -> str:
        done = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True)
        return done.stdout.strip() if done.returncode == 0 else "unknown"

    aside = [":(exclude).venv"]
    if out is not None and out.resolve().is_relative_to(REPO):
        aside.append(f":(exclude){out.resolve().relative_to(REPO)}")
    return {"commit": git("rev-parse", "--short", "HEAD"),
            "clean_tree": git("status", "--porcelain", "--", ".", *aside) == ""}


def command_of(benchmark: Benchmark, out: Path) -> str:
    return benchmark.command.format(out=out, store=out / "store")


def run(benchmarks: list[Benchmark], out: Path, again: bool, jobs: int = 1) -> dict:
    """Each benchmark's command, its output to ``out/<name>.txt``; the manifest, written after each one.

    Benchmarks start in the order given once what they need has passed, none before an earlier one that is
    ready: one at a time, or up to ``jobs`` of one core each side by side, never beside a timed one. Each
    has a Prefect home of its own, so flows side by side share no database, and records the commit it ran
    at. One whose need did not pass is recorded as not run (exit status None). Interrupted, the run stops
    the benchmarks it started."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "manifest.json"
    manifest = json.loads(path.read_text()) if path.exists() else {}
    manifest.setdefault("started", datetime.now(timezone.utc).isoformat(timespec="seconds"))
    manifest["machine"] = machine(out)
    done = manifest.setdefault("benchmarks", {})

    def save() -> None:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(manifest, indent=1) + "\n")
        tmp.replace(path)

    pending = []
    for b in benchmarks:
        if b.name in done and done[b.name]["rc"] == 0 and not again:
            print(f"{b.name}: in the manifest already, skipped", flush=True)
        else:
            pending.append(b)
    running: dict[str, tuple[Benchmark, subprocess.Popen, float, set[str], dict]] = {}
    try:
        while pending or running:
            for b in list(pending):
                waiting = [n for n in b.needs if n in running or any(p.name == n for p in pending)]
                failed = [n for n in b.needs if n not in waiting and not _passed(n, done, out)]
                if failed:
                    pending.remove(b)
                    done[b.name] = {"command": command_of(b, out), "rc": None, "seconds": 0.0,
                                    "not_run": f"needs {', '.join(failed)}, which has not passed in this folder "
                                               "or whose store is gone", **_commit(out)}
                    save()
                    print(f"{b.name}: not run, it {done[b.name]['not_run']} (run it too: --only)", flush=True)
                elif not waiting:
                    if not _fits(b, [r[0] for r in running.values()], jobs):
                        break  # its turn: none after it starts first, or a timed one would wait for good
                    pending.remove(b)
                    running[b.name] = _start(b, out, running)
            time.sleep(0.5)
            for name, (b, process, started, beside, commit) in list(running.items()):
                if process.poll() is None:
                    continue
                del running[name]
                done[name] = {"command": command_of(b, out), "rc": process.returncode,
                              "seconds": round(time.perf_counter() - started, 1),
                              "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                              **commit, "simd": manifest["machine"]["simd"], "beside": sorted(beside)}
                save()
                print(f"{name}: rc {process.returncode} in {done[name]['seconds']:.0f} s", flush=True)
    finally:
        _stop([process for _, process, _, _, _ in running.values()])
    return manifest


def _stop(processes: list[subprocess.Popen], grace_s: float = 10.0) -> None:
    """Stop interrupted benchmarks' process groups, none left running to be started twice: SIGTERM, then
    SIGKILL for a group still there after ``grace_s`` (a Prefect flow may take SIGTERM and go on)."""
    for signum in (signal.SIGTERM, signal.SIGKILL):
        for process in processes:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signum)
        deadline = time.monotonic() + grace_s
        while any(_group_alive(p) for p in processes) and time.monotonic() < deadline:
            time.sleep(0.1)
        if not any(_group_alive(p) for p in processes):
            return


def _group_alive(process: subprocess.Popen) -> bool:
    """Whether any process of the group ``process`` leads is still running (the leader reaped first). A killed
    child left a zombie until whoever adopted it reaps it does not count: it runs nothing."""
    process.poll()
    try:
        os.killpg(process.pid, 0)
    except ProcessLookupError:
        return False
    if not Path("/proc/self/stat").exists():  # no process table to tell a zombie by
        return True
    states = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError):
            fields = stat.read_text().rsplit(")", 1)[1].split()  # after "pid (comm)": state, ppid, pgrp, ...
            if int(fields[2]) == process.pid:
                states.append(fields[0])
    return any(state != "Z" for state in states)


def _passed(name: str, done: dict, out: Path) -> bool:
    """Whether benchmark ``name`` passed in this run and what it keeps for others is still there (a store
    is not committed: a resumed run in a fresh checkout must run it again)."""
    keeps = next((b.keeps for b in BENCHMARKS if b.name == name), None)
    return done.get(name, {}).get("rc") == 0 and (keeps is None or (out / keeps).is_dir())


def _start(b: Benchmark, out: Path, running: dict) -> tuple[Benchmark, subprocess.Popen, float, set[str], dict]:
    """``b`` started in a process group of its own, its output to ``out/<name>.txt``, beside ``running``."""
    command = command_of(b, out)
    print(f"{b.name}: {command}", flush=True)
    prefect_home = (out / "prefect" / b.name).resolve()
    prefect_home.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(REPO), AFFORDANCE_HOME=str(out / "store"), PREFECT_HOME=str(prefect_home))
    commit = _commit(out)
    with open(out / f"{b.name}.txt", "w") as log:
        process = subprocess.Popen(command, shell=True, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True)
    for entry in running.values():
        entry[3].add(b.name)
    return b, process, time.perf_counter(), set(running), commit


def _fits(b: Benchmark, running: list[Benchmark], jobs: int) -> bool:
    """Whether ``b`` may start beside ``running``: alone always; else all of one core and none timed, at
    most ``jobs`` of them."""
    return not running or (b.cores == 1 and not b.timed and all(r.cores == 1 and not r.timed for r in running)
                           and len(running) < jobs)


def _results(text: str) -> list[str]:
    """A benchmark's output as the report shows it: its tables and summary lines, block by block (blocks
    are runs of lines between blank lines); per-item progress lines and Prefect's log lines left out."""
    kept = []
    for block in re.split(r"\n\s*\n", text):
        rows = [line for line in block.splitlines()
                if line.strip() and not _PROGRESS.match(line) and "| INFO " not in line and "| WARNING " not in line]
        if rows:
            kept += rows + [""]
    return kept


def report(manifest: dict, out: Path) -> str:
    """The run as markdown: when and where, then each benchmark's command and its output's markdown lines."""
    m = manifest["machine"]
    lines = ["# Benchmarks", "",
             f"One run of `benchmarks/run_all.py`, started {manifest['started']}, commit {m['commit']}"
             f"{'' if m['clean_tree'] else ' (with uncommitted changes)'}, on {m['cores']} cores of {m['cpu']}, "
             f"{m['memory']} memory, Python {m['python']}. Compare rows of this run only.", ""]
    if any(entry.get("commit", "unknown") != m["commit"] for entry in manifest["benchmarks"].values()):
        lines[-2] += " A resumed run: the benchmarks that ran at another commit say which."
    by_name = {b.name: b for b in BENCHMARKS}
    order = {b.name: i for i, b in enumerate(BENCHMARKS)}
    for name in sorted(manifest["benchmarks"], key=lambda n: order.get(n, len(order))):
        entry, b = manifest["benchmarks"][name], by_name.get(name)
        commit = entry.get("commit", "unknown")
        at = "" if commit == m["commit"] else f", at commit {commit}"
        beside = f", beside {', '.join(entry['beside'])} (a core each)" if entry.get("beside") else ""
        status = (f"Not run: it {entry['not_run']}" if entry["rc"] is None
                  else f"Exit status {entry['rc']}, {entry['seconds'] / 60:.1f} minutes{at}{beside}")
        lines += [f"## {b.title if b else name}", "", f"    {entry['command']}", "", f"{status}.", ""]
        text = (out / f"{name}.txt").read_text() if (out / f"{name}.txt").exists() else ""
        lines += _results(text)
    return "\n".join(lines).rstrip() + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="folder of this run (outputs, manifest, report)")
    parser.add_argument("--only", default="", help="comma-separated benchmark names (see --list), run in this "
                        "order (the report keeps the list's)")
    parser.add_argument("--again", action="store_true", help="rerun benchmarks the manifest already has")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and their estimated minutes")
    parser.add_argument("--report-only", action="store_true", help="write the report of an existing run")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="cores to fill: one-core benchmarks that are not timed run side by side (default: all)")
    args = parser.parse_args()
    if args.list:
        for b in BENCHMARKS:
            print(f"{b.name:<26} ~{b.minutes:>4.0f} min  {b.title}")
        print(f"{'total':<26} ~{sum(b.minutes for b in BENCHMARKS):>4.0f} min, one after another")
        return
    if args.out is None:
        parser.error("--out is required (except with --list)")
    names = [n for n in args.only.split(",") if n]
    unknown = sorted(set(names) - {b.name for b in BENCHMARKS})
    if unknown:
        parser.error(f"unknown benchmarks: {', '.join(unknown)} (see --list)")
    if len(set(names)) < len(names):
        parser.error(f"--only names a benchmark twice: {args.only}")
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    by_name = {b.name: b for b in BENCHMARKS}
    chosen = [by_name[n] for n in names] if names else list(BENCHMARKS)  # run in --only's order
    if args.report_only:
        path = args.out / "manifest.json"
        if not path.exists():
            parser.error(f"{path}: no manifest; run the benchmarks first")
        manifest = json.loads(path.read_text())
    else:
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so the run stops what it started
        manifest = run(chosen, args.out, args.again, args.jobs)
    (args.out / "benchmarks.md").write_text(report(manifest, args.out))
    print(f"wrote {args.out / 'benchmarks.md'}")
    failed = [n for n, e in manifest["benchmarks"].items() if e["rc"] != 0]
    if failed:
        print(f"error: {len(failed)} benchmarks failed: {', '.join(failed)} (their output: {args.out}/<name>.txt)",
              file=sys.stderr)
        raise SystemExit(1)


if __name__ == "__main__":
    main()

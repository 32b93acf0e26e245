"""benchmarks/run_all.py: one run of every documented benchmark, its manifest and its report."""

import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import benchmark_module

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "run_all.py"


def run_all(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=REPO, capture_output=True, text=True)


def test_every_documented_benchmark_script_is_in_the_run():
    listed = run_all("--list")
    assert listed.returncode == 0
    text = SCRIPT.read_text()
    for script in sorted((REPO / "benchmarks").glob("*.py")):
        if script.name not in ("run_all.py", "scan_copies.py"):  # scan_copies makes inputs, not figures
            assert f"benchmarks/{script.name}" in text, script.name
    assert "scripts/toolweb_study.sh" in text and "total" in listed.stdout


def test_a_report_keeps_the_tables_and_summaries_and_drops_progress_lines(tmp_path):
    (tmp_path / "segmentation_clean.txt").write_text(
        "bottle_1         true 2  default 0.781 (6)  auto 0.822 (1)  2.60/6.62 s\n"
        "bottle_2         true 2  default 0.893 (6)  auto 0.895 (3)  3.55/4.77 s\n"
        "12:00:00.000 | INFO    | prefect - a log line\n\n"
        "| class | n | Rand auto |\n|---|---|---|\n| bottle | 2 | 0.858 |\n\n"
        "slowest cloud, auto: 6.62 s\n")
    manifest = {"started": "2026-12-19T00:00:00+00:00",
                "machine": {"host": "h", "cpu": "a CPU", "cores": 2, "memory": "24 GB", "python": "3.11",
                            "commit": "abc1234", "clean_tree": True},
                "benchmarks": {"segmentation_clean": {"command": "python benchmarks/segmentation.py", "rc": 0,
                                                      "seconds": 60.0, "finished": "2026-12-19T00:01:00+00:00",
                                                      "commit": "0ld0001"},
                               "mass": {"command": "python benchmarks/mass.py", "rc": 0, "seconds": 6.0,
                                        "finished": "2026-12-19T00:02:00+00:00", "commit": "abc1234"}}}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    done = run_all("--out", str(tmp_path), "--report-only")
    assert done.returncode == 0, done.stderr
    report = (tmp_path / "benchmarks.md").read_text()
    assert "commit abc1234" in report and "## Segmentation by family folds: clean clouds" in report
    assert "| bottle | 2 | 0.858 |" in report and "slowest cloud, auto: 6.62 s" in report
    assert "bottle_1         true" not in report and "INFO" not in report
    # a run resumed at a later commit names the earlier one beside the benchmarks it ran
    assert "1.0 minutes, at commit 0ld0001." in report and "0.1 minutes." in report and "A resumed run" in report


def test_a_failed_benchmark_makes_the_run_exit_1(tmp_path):
    manifest = {"started": "2026-12-19T00:00:00+00:00",
                "machine": {"host": "h", "cpu": "c", "cores": 2, "memory": "m", "python": "3.11", "commit": "x",
                            "clean_tree": False},
                "benchmarks": {"mass": {"command": "python benchmarks/mass.py", "rc": 2, "seconds": 1.0,
                                        "finished": "2026-12-19T00:00:01+00:00"}}}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    done = run_all("--out", str(tmp_path), "--report-only")
    assert done.returncode == 1 and "1 benchmarks failed: mass" in done.stderr
    assert run_all("--out", str(tmp_path), "--only", "nonsense").returncode == 2


def test_one_core_benchmarks_run_side_by_side_timed_ones_alone_and_a_failed_need_stops_its_dependents(tmp_path):
    module = benchmark_module("run_all")
    bench = module.Benchmark
    benchmarks = [bench("a", "A", "sleep 1; echo a", 0.1, cores=1),
                  bench("b", "B", "sleep 1; echo b", 0.1, cores=1),
                  bench("timed", "T", "echo t", 0.1, timed=True),
                  bench("broken", "X", "exit 3", 0.1, cores=1),
                  bench("after_broken", "Y", "echo y", 0.1, cores=1, needs=("broken",)),
                  bench("after_a", "Z", "echo z", 0.1, cores=1, needs=("a",))]
    done = module.run(benchmarks, tmp_path, again=False, jobs=2)["benchmarks"]
    assert "b" in done["a"]["beside"] and "a" in done["b"]["beside"] and done["timed"]["beside"] == []
    assert not any("timed" in entry.get("beside", []) for entry in done.values())
    assert done["broken"]["beside"] in ([], ["after_a"])  # none jumped ahead of the timed one that waited
    assert done["broken"]["rc"] == 3 and done["after_a"]["rc"] == 0
    assert done["after_broken"]["rc"] is None and "needs broken" in done["after_broken"]["not_run"]
    assert (tmp_path / "a.txt").read_text() == "a\n"
    assert set(json.loads((tmp_path / "manifest.json").read_text())["benchmarks"]) == set(done)
    # one after another, nothing is beside anything
    again = module.run(benchmarks[:2], tmp_path / "serial", again=False, jobs=1)["benchmarks"]
    assert again["a"]["beside"] == [] and again["b"]["beside"] == []


def test_every_need_names_a_benchmark_listed_before_it_and_the_store_readers_need_the_study():
    module = benchmark_module("run_all")
    order = [b.name for b in module.BENCHMARKS]
    for i, b in enumerate(module.BENCHMARKS):
        assert set(b.needs) <= set(order[:i]), b.name
        if "{store}" in b.command or b.name in ("scans", "startup"):  # they read the run's store
            assert "study" in b.needs, b.name
    assert run_all("--out", "/tmp/x", "--only", "mass,mass").returncode == 2


def test_a_need_whose_store_is_gone_counts_as_not_passed(tmp_path):
    module = benchmark_module("run_all")
    done = {"study": {"rc": 0}, "mass": {"rc": 0}}
    assert not module._passed("study", done, tmp_path) and module._passed("mass", done, tmp_path)
    (tmp_path / "store").mkdir()
    assert module._passed("study", done, tmp_path) and not module._passed("openings", done, tmp_path)


def test_an_interrupted_benchmark_that_takes_sigterm_and_goes_on_is_killed():
    module = benchmark_module("run_all")
    stubborn = subprocess.Popen(["sh", "-c", "trap '' TERM; sleep 60 & wait"], start_new_session=True)
    module._stop([stubborn], grace_s=0.5)
    assert not module._group_alive(stubborn) and stubborn.returncode is not None

"""benchmarks/inner_walls.py: the shapes behind shells.INNER_WALL_SHARE."""

import subprocess
import sys

from tests.conftest import REPO_ROOT, benchmark_module


def test_each_family_counts_the_parts_its_cells_open_and_those_an_inner_wall_keeps_open():
    module = benchmark_module("inner_walls")
    part = {"label": 0, "action": True, "bare": 0.5}
    rows = [{"tool": "bottle_1", "family": "bottle", "parts": [{**part, "inner_wall": 0.01, "open_by_cells": True,
                                                                 "open": False}]},
            {"tool": "bowl_5", "family": "bowl", "parts": [{**part, "inner_wall": 0.55, "open_by_cells": True,
                                                             "open": True},
                                                            {**part, "inner_wall": 0.0, "open_by_cells": False,
                                                             "open": False}]}]
    families = module.by_family(rows)
    assert families["bottle"] == {"tools": 1, "open_by_cells": 1, "open": 0, "kept": [], "closed": [0.01]}
    assert families["bowl"] == {"tools": 1, "open_by_cells": 1, "open": 1, "kept": [0.55], "closed": []}


def test_a_folder_without_the_ratings_is_one_line_and_exit_2(tmp_path):
    done = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "inner_walls.py"), "--toolweb",
                           str(tmp_path), "--out", str(tmp_path / "o.json")], cwd=REPO_ROOT, capture_output=True,
                          text=True)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "no such file" in done.stderr
    assert not (tmp_path / "o.json").exists()

"""``affordance generate`` and ``affordance dataset info``: bad input is one line and exit 2 (before Prefect
starts where it can be told then); failed variants exit 1 and say where their errors are."""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO_ROOT


def affordance(*args):
    return subprocess.run([sys.executable, "-m", "affordance", *args], capture_output=True, text=True, cwd=REPO_ROOT)


@pytest.mark.parametrize("args, message", [
    (["generate", "--base", "nosuch.ply"], "nosuch.ply"),
    (["generate", "--base", "hammer", "--grasp-label", "9"], "hammer: has no part 9"),
    (["generate", "--base", "hammer", "--dask-address", "tcp://x:1"], "--dask-address needs --runner dask"),
    (["generate", "--base", "hammer", "--dataset", "../up"], "not a usable dataset name"),
    (["generate"], "Missing option '--base'"),
])
def test_generate_refuses_bad_input_in_one_line(args, message):
    result = affordance(*args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr and "prefect" not in result.stderr.lower()


def test_dataset_info_of_a_missing_dataset(tmp_path):
    result = affordance("dataset", "info", "nothing", "--store", str(tmp_path))
    assert result.returncode == 2 and result.stderr.strip() == f"error: {tmp_path}/datasets/nothing: no such dataset"


def test_a_corrupt_dataset_file_is_one_line_before_prefect_starts(tmp_path):
    bad = tmp_path / "datasets" / "broken" / "pencil" / "0123456789abcdef.parquet"
    bad.parent.mkdir(parents=True)
    bad.write_bytes(b"PAR1 not really")
    result = affordance("generate", "--base", "pencil", "--dataset", "broken", "--store", str(tmp_path))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert result.stderr.startswith(f"error: {bad}: not a readable Parquet file")


def test_a_degenerate_base_is_one_line_and_exit_2(prefect_server, tmp_path):
    import numpy as np

    from affordance_core.cloud import ToolCloud
    from affordance_core.io import save_ply

    flat = save_ply(ToolCloud(points=np.zeros((400, 3)), labels=np.repeat([1, 2], 200), name="flat"),
                    tmp_path / "flat.ply")
    env = {**os.environ, "PREFECT_API_URL": prefect_server}
    result = subprocess.run([sys.executable, "-m", "affordance", "generate", "--base", str(flat), "--grasp-label", "1",
                             "--action-label", "2", "--store", str(tmp_path)], capture_output=True, text=True,
                            cwd=REPO_ROOT, env=env)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert errors == [f"error: {flat}: all 400 points coincide; the cloud has no size"]


def test_failed_variants_exit_1_and_say_where_their_errors_are(prefect_server, tmp_path, monkeypatch):
    from click.testing import CliRunner

    import affordance_core.rows as dataset_rows
    import flows.generate as generate
    import tasks.simulate as simulate
    from affordance.cli import cli

    design = generate.design_variants
    monkeypatch.setattr(generate, "design_variants", lambda *a, **kw: design(*a, **kw)[:2])
    monkeypatch.setattr(generate, "simulate_variant",
                        simulate.simulate_variant.with_options(refresh_cache=True, retry_delay_seconds=0))

    def broken(*args):
        raise ValueError("this shape can't be realised")

    monkeypatch.setattr(dataset_rows, "variant_row", broken)
    result = CliRunner().invoke(cli, ["generate", "--base", "hammer", "--steps", "1", "--dataset", "bad",
                                      "--store", str(tmp_path)])
    assert result.exit_code == 1
    assert result.stderr.strip().splitlines()[-1] == (
        f"error: 2 of 2 variants failed after their retries; their rows, with the error, are kept in "
        f"{tmp_path}/datasets-aside/bad/failed (affordance dataset info bad --failed lists them); a rerun tries "
        f"them again")
    listed = CliRunner().invoke(cli, ["dataset", "info", "bad", "--store", str(tmp_path), "--failed", "--json"])
    assert listed.exit_code == 0
    assert [f["error"] for f in json.loads(listed.stdout)["failed"]] == ["ValueError: this shape can't be realised"] * 2

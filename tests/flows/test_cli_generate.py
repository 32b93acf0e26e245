"""``affordance generate`` and ``affordance dataset info``: bad input is one line and exit 2, before Prefect starts."""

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

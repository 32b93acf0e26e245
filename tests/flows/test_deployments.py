"""prefect.yaml: every deployment's entrypoint is a flow and its parameters fit the flow's signature."""

import importlib
import inspect

import yaml
from prefect import Flow

from affordance_core.tools import BUILTIN_TOOLS
from storage.dataset import default_dataset
from tests.conftest import REPO_ROOT


def test_deployments_point_at_flows_with_valid_parameters():
    project = yaml.safe_load((REPO_ROOT / "prefect.yaml").read_text())
    deployments = project["deployments"]
    assert {d["name"] for d in deployments} >= {"nightly-default", "adhoc", "nightly-train-evaluate", "train-adhoc",
                                               "evaluate-adhoc"}
    for deployment in deployments:
        path, name = deployment["entrypoint"].split(":")
        flow = getattr(importlib.import_module(path.removesuffix(".py").replace("/", ".")), name)
        assert isinstance(flow, Flow)
        inspect.signature(flow.fn).bind(**deployment["parameters"])
        assert deployment["work_pool"]["name"] == "affordance-process"
    nightly = next(d for d in deployments if d["name"] == "nightly-default")
    assert nightly["schedules"][0]["cron"] == "0 2 * * *"
    lifting = next(d for d in deployments if d["name"] == "weekly-lifting")  # a task's own dataset, regenerated
    assert lifting["parameters"]["task"] == "lifting_pancake" == default_dataset(lifting["parameters"]["task"])
    assert lifting["parameters"]["dataset"] == "lifting_pancake" and set(lifting["parameters"]["base_tools"]) <= set(
        BUILTIN_TOOLS)

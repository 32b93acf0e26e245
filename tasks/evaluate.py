"""Evaluation tasks: one labelled tool judged by every predictor, the simulator and the baselines."""

from __future__ import annotations

from prefect import task
from prefect.cache_policies import NO_CACHE

from affordance_core import judging
from affordance_core.assembly import NATURAL_PAIRS
from affordance_core.evaluation import LabelledTool
from affordance_core.predictor import Predictor
from affordance_core.task import DEFAULT_TASK


@task(cache_policy=NO_CACHE, task_run_name="judge-{tool.path.stem}")
def judge_tool(tool: LabelledTool, predictors: dict[str, list[Predictor]], primary: str,
               n_trials: int = 10, n_pairs: int = NATURAL_PAIRS, task: str = DEFAULT_TASK) -> dict:
    """``judging.judge_tool``: every judge's category (and outcome) for one tool; an error row if it can't be."""
    return judging.judge_tool(tool, predictors, primary, n_trials, n_pairs, task)

"""Commands that learn and judge: train predictors (Prefect flow), list the registry, evaluate against ratings."""

from __future__ import annotations

import warnings
from pathlib import Path

import click

from affordance.cli.app import Failed, cli, run_flow
from affordance.cli.options import (emit, json_option, predictor_names_option, store_option, task_option,
                                    trials_option)
from affordance_core.errors import ToolInputError
from affordance_core.task import DEFAULT_TASK, task_spec


def _rmse_shown(metrics: dict, task_name: str) -> str:
    """A predictor's test RMSE in its task's display unit (``-`` when it has none)."""
    spec = task_spec(task_name)
    rmse = metrics.get(f"rmse_{spec.unit}")
    return "-" if rmse is None else spec.shown(rmse, 2)


def _print_trained(result: dict) -> None:
    for s in result["predictors"]:
        click.echo(f"{s['predictor']}: {s['members']} nets on {s['rows']} rows of {s['task']}; test RMSE "
                   f"{_rmse_shown(s, s['task'])}, R^2 {s['r2']:.3f}, category exact {100 * s['category_exact']:.0f}% "
                   f"-> {s['path']}")


@cli.command(help="Train predictors on a stored dataset (Prefect flow train_predictors) into the model registry. "
                  "Default: the thesis' HO, HP+I and HP-I on the default dataset (hammering); a dataset of another "
                  "task trains MB+IM of that task (registered as MB+IM@TASK), and lifting's thesis-style SO, "
                  "SP+I and SP-I (spatula for hammer) or scooping's LO, LP+I and LP-I (ladle) when named. MB+IM, "
                  "ours, learns from every base tool of its dataset; --folds K also trains K ensembles that each "
                  "leave a K-th of the tool families (ToolWeb classes and their near-synonyms) out, which `evaluate` "
                  "uses to judge each tool by nets that never saw a ToolWeb tool of its family (the built-in tools "
                  "stay in every fold).")
@click.option("--dataset", default="default", show_default=True, help="dataset to learn from")
@click.option("--predictor", "predictors", multiple=True,
              help="HO, HP+I, HP-I or MB+IM; lifting's SO, SP+I, SP-I, scooping's LO, LP+I, LP-I, or MB+IM "
                   "(repeatable; default: HO, HP+I, HP-I; another task: MB+IM)")
@click.option("--members", default=10, show_default=True, type=click.IntRange(1, 100), help="nets per ensemble")
@click.option("--folds", default=0, show_default=True, type=click.IntRange(0, 50),
              help="class folds for MB+IM's honest evaluation (0: none)")
@store_option
@json_option("print the summaries as one JSON object")
def train(dataset: str, predictors: tuple[str, ...], members: int, folds: int, store: Path | None,
          as_json: bool) -> None:
    from affordance_core.learning import task_specs
    from affordance_core.task import TASK_MODULES
    from storage.dataset import dataset_path, dataset_task

    known = list(dict.fromkeys(name for task in TASK_MODULES for name in task_specs(task)))
    unknown = [p for p in predictors if p not in known]
    if unknown:
        raise click.UsageError(f"unknown predictor {unknown[0]!r} (known: {', '.join(known)})")
    if not dataset_path(dataset, store).is_dir():
        raise ToolInputError(dataset_path(dataset, store), "no such dataset; build it with 'affordance generate'")
    task_name = dataset_task(dataset, store) or DEFAULT_TASK
    specs = task_specs(task_name)
    unknown = [p for p in predictors if p not in specs]
    if unknown:
        raise click.UsageError(f"predictor {unknown[0]!r} is not one of {task_name}'s (known: {', '.join(specs)})")
    from flows.train import train_predictors

    summaries = run_flow(train_predictors, dataset, list(predictors) or None, None if store is None else str(store),
                         members, folds)
    emit({"dataset": dataset, "predictors": summaries}, as_json, _print_trained)


def _print_registry(result: dict) -> None:
    for e in result["predictors"]:
        click.echo(f"{e['name']:<14} {'shipped' if e['shipped'] else 'stored':<7} {e['model_id']} {e['created_at']:<25} "
                   f"{e['task']}, dataset {e['dataset']}, test RMSE {_rmse_shown(e['test'], e['task'])}")


@cli.command(help="List the predictors in the registry (stored, newest first) and those shipped in the package.")
@store_option
@json_option()
def predictors(store: Path | None, as_json: bool) -> None:
    from storage.registry import list_predictors

    emit({"predictors": [e.to_dict() for e in list_predictors(store)]}, as_json, _print_registry)


def _print_report(report: dict, out_dir: Path) -> None:
    click.echo(f"{len(report['tools'])} tools judged ({len(report['errors'])} could not be) -> {out_dir}/report.md")
    width = max(10, *map(len, report["judges"]))
    click.echo(f"{'judge':<{width}} {'mean|diff|':>10} {'exact':>6} {'within1':>8} {'spearman':>9} {'vs sim':>7}")
    for name in report["judges"]:
        s = report["summary"][name]
        vs = s.get("vs_simulator", {}).get("mean_abs_category_diff", float("nan"))
        click.echo(f"{name:<{width}} {s['mean_abs_category_diff']:>10.2f} {100 * s['exact']:>5.0f}% "
                   f"{100 * s['within_one']:>7.0f}% {s['spearman_outcome_rating']:>9.2f} {vs:>7.2f}")


@cli.command(help="Judge every tool of a labels CSV (file,mass_kg,rating; ToolWeb's CSVs as they are) for a task "
                  "(hammering by default) with each of its predictors, the simulator, hammering's ideal blow worked "
                  "out by hand and two baselines; write report.json, report.md and PNG charts (Prefect flow "
                  "evaluate_predictors).")
@task_option
@click.option("--tools", "tools_dir", required=True, type=click.Path(path_type=Path), help="folder of tool files")
@click.option("--labels", "labels_csv", type=click.Path(path_type=Path),
              help="file,mass_kg,rating CSV (default: the task's ToolWeb ratings in the tools folder, "
                   "e.g. groundtruth_lifting_pancake.csv)")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="folder for the report")
@predictor_names_option
@trials_option
@click.option("--pairs", "n_pairs", default=1, show_default=True, type=click.IntRange(1, 132),
              help="1: each tool held by its most plausible pair; N: each judge's deepest of the N most plausible")
@click.option("--limit", type=click.IntRange(1, 100_000), help="only the first N tools (a quick look)")
@store_option
def evaluate(task_name: str, tools_dir: Path, labels_csv: Path | None, out_dir: Path, names: tuple[str, ...],
             n_trials: int, n_pairs: int, limit: int | None, store: Path | None) -> None:
    from affordance_core.evaluation import read_labels
    from storage.registry import task_predictors

    labels_csv = labels_csv or tools_dir / task_spec(task_name).ratings_csv
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the flow warns about left-out rows itself
        read_labels(labels_csv, tools_dir)  # bad labels and predictors fail before Prefect starts
    task_predictors(names, task_name, store)
    from flows.evaluate import evaluate_predictors

    report = run_flow(evaluate_predictors, str(tools_dir), str(labels_csv), str(out_dir), list(names) or None,
                      None if store is None else str(store), n_trials, limit, n_pairs, task_name)
    _print_report(report, out_dir)
    if report["errors"]:
        raise Failed(f"{len(report['errors'])} of {len(report['errors']) + len(report['tools'])} tools could not "
                     f"be judged (listed under 'errors' in {out_dir}/report.json), e.g. {report['errors'][0]}")

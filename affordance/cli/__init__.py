"""The ``affordance`` command line (click): ``app`` holds the group and its exit statuses, ``options`` the
options and helpers the commands share; the commands live by what they work on: ``tool`` (info, tools,
show, export, segment, fit), ``predict`` (simulate, score), ``data`` (variants, generate, dataset) and
``learn`` (train, predictors, evaluate)."""

from affordance.cli.app import cli, main
from affordance.cli import data, learn, predict, tool  # noqa: E402,F401  (each module registers its commands)

__all__ = ["cli", "main"]

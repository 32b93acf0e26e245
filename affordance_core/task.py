"""Tasks: what a tool is asked to do, each with its own world, seeded trial, outcome and categories.

A task module (``hammering``, ``lifting``, ``scooping``) owns its scene builder, its
trial (seeded, randomised like a person's repetitions), its outcome with units, the
category edges of that outcome and how the tool is held for it. Everything
downstream (the simulate and score commands, reports) names its task.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # this module stays light: the CLI reads the task names before it imports numpy
    from affordance_core.model import ToolModel
    from affordance_core.trials import TrialsResult

DEFAULT_TASK = "hammering"


@dataclass(frozen=True)
class Task:
    """A task: its name, outcome (``unit``; the mode's ``bin_width`` in that unit; ``display``: a factor and
    unit for people, ``trial_decimals`` for one trial), category edges in words, simulator version, ToolWeb's
    ratings file, and its world's functions (``build_scene(model)``, ``trial_setup(seed, i, params)``,
    ``run_trial(scene, setup, observer)``, ``camera(scene)``, ``category(outcome)``)."""

    name: str
    summary: str
    outcome: str
    unit: str
    bin_width: float
    display: tuple[float, str]
    edges: str
    sim_version: str
    ratings_csv: str
    category: Callable[[float], int]
    build_scene: Callable
    trial_setup: Callable
    run_trial: Callable
    camera: Callable
    frame_interval_s: float
    trial_decimals: int = 0
    """Decimals of one trial's outcome as people read it (a nail's depth to 0.1 mm)."""
    outcome_choices: dict[str, Callable] | None = field(default=None, compare=False)
    """For a task whose outcome has a calibrated constant of its own (how high counts as lifted): a trial's
    outcome under each candidate (name -> function of the trial), for ``benchmarks/task_calibration.py`` to
    choose among."""

    @classmethod
    def from_module(cls, module: ModuleType) -> "Task":
        return cls(name=module.NAME, summary=module.SUMMARY, outcome=module.OUTCOME, unit=module.UNIT,
                   bin_width=module.BIN_WIDTH, display=module.DISPLAY, edges=module.EDGES,
                   sim_version=module.SIM_VERSION, ratings_csv=module.RATINGS_CSV, category=module.category,
                   build_scene=module.build_scene, trial_setup=module.trial_setup, run_trial=module.run_trial,
                   camera=module.camera, frame_interval_s=module.FRAME_INTERVAL_S,
                   trial_decimals=getattr(module, "TRIAL_DECIMALS", 0),
                   outcome_choices=getattr(module, "OUTCOME_CHOICES", None))

    def simulate(self, model: ToolModel, n_trials: int = 10, seed: str | int = 0, *, scene=None,
                 params=None) -> TrialsResult:
        """Run ``n_trials`` seeded trials of a positioned tool and score them: the mode of their outcomes
        (epsilon ``bin_width``) and its category. ``seed`` is the variant's stable id; a prebuilt
        ``scene`` (of this model) replaces ``params`` (the world's constants; the task's defaults if None)."""
        from affordance_core.trials import TrialsResult, binned_mode

        if scene is None:
            scene = self.build_scene(model) if params is None else self.build_scene(model, params)
        trials = tuple(self.run_trial(scene, self.trial_setup(seed, i, scene.params)) for i in range(n_trials))
        outcomes = tuple(float(t.outcome) for t in trials)
        mode = binned_mode(outcomes, self.bin_width, n_trials)
        return TrialsResult(outcomes=outcomes, statuses=tuple(t.status for t in trials), mode=mode,
                            category=self.category(mode), unit=self.unit, trials=trials)

    def shown(self, value: float, decimals: int = 0) -> str:
        """An outcome as people read it: ``12 mm``, ``7 grains``, ``75 %``."""
        return f"{self.number(value, decimals)} {self.display[1]}"

    def number(self, value: float, decimals: int = 0) -> str:
        """An outcome's number in the unit people read: ``12``, ``12.3`` with one decimal."""
        return f"{value * self.display[0]:.{decimals}f}"

    def to_dict(self) -> dict:
        return {"name": self.name, "summary": self.summary, "outcome": self.outcome, "unit": self.unit,
                "categories": self.edges, "sim_version": self.sim_version, "ratings": self.ratings_csv}


TASK_MODULES = {"hammering": "affordance_core.hammering", "lifting_pancake": "affordance_core.lifting",
                "scooping_grains": "affordance_core.scooping"}
"""Every task by name, and the module that owns its world (imported when first asked for: MuJoCo is slow to
import and most commands need one task at most)."""


def known_task(name: str) -> str:
    """``name`` if it is a task's; a ValueError naming the known ones otherwise (nothing is imported)."""
    if name not in TASK_MODULES:
        raise ValueError(f"unknown task {name!r} (tasks: {', '.join(TASK_MODULES)})")
    return name


@functools.cache
def get_task(name: str) -> Task:
    """The task called ``name``; a ValueError naming the known ones otherwise."""
    return Task.from_module(importlib.import_module(TASK_MODULES[known_task(name)]))


def outcome_key(name: str) -> str:
    """The key task ``name``'s outcome goes by in JSON and reports: hammering's ``depth_m`` (so named before
    there were other tasks; nothing is imported for it), another task's its unit (``share``, ``grains``)."""
    return "depth_m" if known_task(name) == DEFAULT_TASK else get_task(name).unit


def sim_version(name: str) -> str:
    """Task ``name``'s simulator version as its module says at call time (ids and keys name it; MuJoCo is
    imported only now)."""
    return str(importlib.import_module(TASK_MODULES[known_task(name)]).SIM_VERSION)

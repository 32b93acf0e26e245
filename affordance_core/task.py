"""Tasks: what a tool is asked to do, each with its own outcome and categories, world and seeded trial.

``TASK_SPECS`` says what each task's outcome is (its unit, its key in JSON and
reports, how people read it) and how it is graded (``categories``); reading it
imports nothing heavy, so scoring, training and reports need no MuJoCo. A task
module (``hammering``, ``lifting``, ``scooping``) owns its world: the scene
builder, the trial (seeded, randomised like a person's repetitions) and how
the tool is held for it; ``get_task`` joins the two. Everything downstream (the
simulate and score commands, datasets, predictors, reports) names its task.
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from types import ModuleType
from typing import TYPE_CHECKING

from affordance_core.categories import GRAINS_EDGES, SHARE_EDGES, depth_category, grains_category, share_category

if TYPE_CHECKING:  # this module stays light: the CLI reads the task names before it imports numpy
    from affordance_core.model import ToolModel
    from affordance_core.trials import TrialsResult

DEFAULT_TASK = "hammering"


@dataclass(frozen=True, kw_only=True)
class TaskSpec:
    """What a task is without its world (nothing heavy is imported: reading, grading and showing outcomes
    needs no MuJoCo): its name, outcome (``unit``; ``key``, its name in JSON and reports; the score's
    ``bin_width`` in that unit and its ``aggregate`` of the trials, ``trials.AGGREGATES``; ``display``: a factor
    and unit for people, ``trial_decimals`` for one trial), its ``category(outcome)`` and edges in words, and
    ToolWeb's ratings file."""

    name: str
    summary: str
    outcome: str
    unit: str
    key: str
    bin_width: float
    display: tuple[float, str]
    edges: str
    ratings_csv: str
    category: Callable[[float], int]
    trial_decimals: int = 0
    """Decimals of one trial's outcome as people read it (a nail's depth to 0.1 mm)."""
    aggregate: str = "mode"
    """How a variant's trials make its score: a key of ``trials.AGGREGATES`` (their mode, or their mean)."""
    outcome_bounds: tuple[float, float] = (0.0, math.inf)
    """The least and the most one trial can give, in ``unit`` (a depth in m or a count from 0; a share from 0 to
    1; within them ``category_knots``' ends): a predictor's outcome is clipped to them, since a regression
    overshoots where the world cannot."""
    holds_blades: bool = True
    """Whether a person may hold a tool by a blade beside its handle for this task (``parts.blade_beside_handle``);
    if not, such pairs rank after every other (``--pairs N`` may still reach them). Hammering may: a knife held by
    its blade strikes with its handle, as the natural grip ranks it and as the simulator was calibrated. Lifting
    and scooping may not: a person slides or dips a knife's blade holding its handle."""
    category_knots: tuple[float, ...] | None = None
    """The outcome at the foot of category 1, at the three edges and at the top of category 4 (the most a trial
    can give): ours learns the outcome mapped piecewise linearly through them onto one unit per category, so
    that each category weighs alike however its edges lie (``predictor.to_category_scale``); None: the outcome
    as it is."""

    sorted_action_axes: bool = False
    """Whether the world lays the action part by its principal axes whatever their labels (lifting: its thinnest
    axis upright), so that ours learns the action part's semi-axes thinnest first (``predictor.AXES``): the same
    blade is fitted as (2, 50, 100) mm in one tool and (100, 50, 2) mm in another. Only the lengths are sorted:
    e1, e2, kx and ky still describe the fitted z axis, wherever it lands among them."""

    def __post_init__(self) -> None:
        low, high = self.outcome_bounds
        knots = self.category_knots or (low, high)
        if not (low < high and low <= knots[0] and knots[-1] <= high):
            raise ValueError(f"task {self.name}: outcome_bounds {self.outcome_bounds} must increase and hold the "
                             f"category knots' ends {knots[0]:g} and {knots[-1]:g}")

    def shown(self, value: float, decimals: int = 0) -> str:
        """An outcome as people read it: ``12 mm``, ``7 grains``, ``75 %``."""
        return f"{self.number(value, decimals)} {self.display[1]}"

    def number(self, value: float, decimals: int = 0) -> str:
        """An outcome's number in the unit people read: ``12``, ``12.3`` with one decimal."""
        return f"{value * self.display[0]:.{decimals}f}"


def _edges_text(what: str, edges: tuple[float, float, float]) -> str:
    return f"{what} > {edges[2]:g}: 4, > {edges[1]:g}: 3, > {edges[0]:g}: 2, else 1"


TASK_SPECS = {spec.name: spec for spec in (
    TaskSpec(name="hammering", summary="a person's arm swings the tool at a nail in wood; the nail's depth",
             outcome="nail depth", unit="m", key="depth_m", bin_width=1e-3, display=(1000.0, "mm"),
             trial_decimals=1, edges="depth >= 10 mm: 4, > 5 mm: 3, > 1 mm: 2, else 1 (DESIGN.md, the Gazebo plugin)",
             ratings_csv="groundtruth_hammering_nail.csv", category=depth_category),
    TaskSpec(name="lifting_pancake", summary="the held tool slides under a pancake on a pan and lifts it; the share "
                                             "of the pancake lifted clear",
             outcome="pancake lifted", unit="share", key="share", bin_width=0.05, display=(100.0, "%"),
             edges=_edges_text("share lifted", SHARE_EDGES), ratings_csv="groundtruth_lifting_pancake.csv",
             category=share_category, outcome_bounds=(0.0, 1.0), category_knots=(0.0, *SHARE_EDGES, 1.0),
             aggregate="mean", holds_blades=False, sorted_action_axes=True),
    TaskSpec(name="scooping_grains", summary="the held tool dips into a box of grains and lifts; the grains it holds",
             outcome="grains held", unit="grains", key="grains", bin_width=1.0, display=(1.0, "grains"),
             edges=_edges_text("grains held", GRAINS_EDGES), ratings_csv="groundtruth_scooping_grains.csv",
             category=grains_category, outcome_bounds=(0.0, 500.0), category_knots=(0.0, *GRAINS_EDGES, 500.0),
             holds_blades=False),  # 500: a box's most grains (scooping.SceneParams.max_grains)
)}
"""Every task's outcome and categories, by name. Hammering's ``key`` is ``depth_m``, as it was named before
there were other tasks; the score's bins: 1 mm (thesis 4.7.1), 5% of a pancake, one grain. Lifting scores the mean
of its trials, the others their mode (``trials.AGGREGATES``)."""


@dataclass(frozen=True, kw_only=True)
class Task(TaskSpec):
    """A task with its world: its simulator version and the functions of its module (``build_scene(model)``,
    ``trial_setup(seed, i, params)``, ``run_trial(scene, setup, observer)``, ``camera(scene)``)."""

    sim_version: str
    build_scene: Callable
    trial_setup: Callable
    run_trial: Callable
    camera: Callable
    frame_interval_s: float
    outcome_choices: dict[str, Callable] | None = field(default=None, compare=False)
    """For a task whose outcome has a calibrated constant of its own (how high counts as lifted): a trial's
    outcome under each candidate (name -> function of the trial), for ``benchmarks/task_calibration.py`` to
    choose among."""
    world_choices: dict[str, object] | None = field(default=None, compare=False)
    """For a task whose world has a calibrated constant (the side of scooping's box across the swing): the
    candidate worlds (name -> the module's ``SceneParams``), the shipped default first (its trials are a
    calibration row's outcomes), for ``benchmarks/task_calibration.py`` to simulate every tool in and choose
    among."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.outcome_choices and self.world_choices:
            raise ValueError(f"task {self.name}: outcome choices and world choices cannot be calibrated together")

    @classmethod
    def from_module(cls, spec: TaskSpec, module: ModuleType) -> "Task":
        """The task of ``spec`` with ``module``'s world; a spec whose aggregate cannot score trials is refused
        here, where numpy is imported anyway (a spec alone stays light)."""
        from affordance_core.trials import AGGREGATES

        if spec.aggregate not in AGGREGATES:
            raise ValueError(f"task {spec.name}: aggregate {spec.aggregate!r} is none of {', '.join(AGGREGATES)}")
        return cls(**{f.name: getattr(spec, f.name) for f in fields(TaskSpec)}, sim_version=module.SIM_VERSION,
                   build_scene=module.build_scene, trial_setup=module.trial_setup, run_trial=module.run_trial,
                   camera=module.camera, frame_interval_s=module.FRAME_INTERVAL_S,
                   outcome_choices=getattr(module, "OUTCOME_CHOICES", None),
                   world_choices=getattr(module, "WORLD_CHOICES", None))

    def simulate(self, model: ToolModel, n_trials: int = 10, seed: str | int = 0, *, scene=None,
                 params=None) -> TrialsResult:
        """Run ``n_trials`` seeded trials of a positioned tool and score them: the task's ``aggregate`` of their
        outcomes (binned at ``bin_width``) and its category. ``seed`` is the variant's stable id; a prebuilt
        ``scene`` (of this model) replaces ``params`` (the world's constants; the task's defaults if None)."""
        from affordance_core.trials import AGGREGATES, TrialsResult

        if scene is None:
            scene = self.build_scene(model) if params is None else self.build_scene(model, params)
        trials = tuple(self.run_trial(scene, self.trial_setup(seed, i, scene.params)) for i in range(n_trials))
        outcomes = tuple(float(t.outcome) for t in trials)
        score = AGGREGATES[self.aggregate](outcomes, self.bin_width, n_trials)
        return TrialsResult(outcomes=outcomes, statuses=tuple(t.status for t in trials), score=score,
                            category=self.category(score), unit=self.unit, aggregate=self.aggregate, trials=trials)

    def to_dict(self) -> dict:
        return {"name": self.name, "summary": self.summary, "outcome": self.outcome, "unit": self.unit,
                "aggregate": self.aggregate,
                "outcome_bounds": [b if math.isfinite(b) else None for b in self.outcome_bounds],  # JSON: no inf
                "holds_blades": self.holds_blades, "categories": self.edges, "sim_version": self.sim_version,
                "ratings": self.ratings_csv}


TASK_MODULES = {"hammering": "affordance_core.hammering", "lifting_pancake": "affordance_core.lifting",
                "scooping_grains": "affordance_core.scooping"}
"""Every task by name, and the module that owns its world (imported when first asked for: MuJoCo is slow to
import and most commands need one task at most)."""


def known_task(name: str) -> str:
    """``name`` if it is a task's; a ValueError naming the known ones otherwise (nothing is imported)."""
    if name not in TASK_MODULES:
        raise ValueError(f"unknown task {name!r} (tasks: {', '.join(TASK_MODULES)})")
    return name


def task_spec(name: str) -> TaskSpec:
    """Task ``name``'s outcome and categories (nothing is imported); a ValueError naming the known ones
    otherwise."""
    return TASK_SPECS[known_task(name)]


@functools.cache
def get_task(name: str) -> Task:
    """The task called ``name``, with its world (its module imported: MuJoCo); a ValueError naming the known
    ones otherwise."""
    return Task.from_module(task_spec(name), importlib.import_module(TASK_MODULES[known_task(name)]))


def sim_version(name: str) -> str:
    """Task ``name``'s simulator version as its module says at call time (ids and keys name it; MuJoCo is
    imported only now)."""
    return str(importlib.import_module(TASK_MODULES[known_task(name)]).SIM_VERSION)

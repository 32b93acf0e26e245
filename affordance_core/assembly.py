"""A tool, from what a user names to its positioned models: the one path every command, flow and benchmark takes.

:func:`load` reads a built-in or a tool file once (a file taken in as a scan);
:func:`resolve_mass` settles its mass once (measured, a material's density,
or a built-in's own); :func:`tool_pairs` labels the cloud (segments it when
unlabelled or asked to), fits every part once (a built-in keeps its own
superquadrics unless refitted), takes the (grasp, action) pair given or
proposes the most plausible ones, and positions the tool for each.
:func:`base_model` is the one positioned model a variant design starts from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from affordance_core.cloud import ToolCloud, require_parts
from affordance_core.errors import ToolInputError
from affordance_core.mass import ToolMass, tool_mass
from affordance_core.model import PartFit, ToolModel, build_tool_model, fit_parts, nearest_part
from affordance_core.parts import pairable, propose_pairs
from affordance_core.segmentation import segment
from affordance_core.superquadric import Superquadric
from affordance_core.task import DEFAULT_TASK, task_spec
from affordance_core.tools import BUILTIN_TOOLS, BuiltinTool, resolve_tool

NATURAL_PAIRS = 1
"""Pairs judged per tool by default: the most plausible one (``parts.propose_pairs``), as a person holds it
(thesis 7.1, "intuitive grasping"). More (``max_pairs``) judge by the deepest of the N most plausible, an
optimistic judge (docs/benchmarks.md measures both)."""
BASE_POINTS = 8000
"""Cloud samples of a base tool for variants: enough for positioning and the X-offset, cheap to resample."""


@dataclass(frozen=True, eq=False)
class LoadedTool:
    """A tool as named: its cloud (m) and, for a built-in, the built-in (its parts, pair and mass)."""

    cloud: ToolCloud
    builtin: BuiltinTool | None = None

    @property
    def where(self) -> str:
        """How messages name the tool: its file, else its name."""
        return self.cloud.source or self.cloud.name

    @property
    def own_parts(self) -> dict[int, Superquadric] | None:
        """A built-in's exact superquadrics by label; None for a file."""
        return None if self.builtin is None else {p.label: p.superquadric for p in self.builtin.parts}


@dataclass(frozen=True, eq=False)
class ToolPairs:
    """A fitted tool and one positioned model per (grasp, action) pair, most plausible (or the given) first.

    part_fits: each fitted part's quality (empty where a built-in kept its own
    parts). segmented: whether labels came from ``segmentation.segment`` rather
    than the file.
    """

    cloud: ToolCloud
    models: Mapping[tuple[int, int], ToolModel]
    part_fits: Mapping[int, PartFit]
    segmented: bool

    @property
    def first_model(self) -> ToolModel:
        """The model of the given pair, or of the most plausible one."""
        return next(iter(self.models.values()))


def load(spec: str, *, n_points: int = 30_000, seed: int = 0, units: str = "m", scale: float | None = None,
         how: str = "rerun with {fix}") -> LoadedTool:
    """A built-in by name or a tool file by path (``tools.resolve_tool``: units, the scan intake, ``how``)."""
    cloud = resolve_tool(spec, n_points=n_points, seed=seed, units=units, scale=scale, how=how)
    return LoadedTool(cloud, BUILTIN_TOOLS.get(spec.lower()))


def labelled(cloud: ToolCloud, resegment: bool = False) -> tuple[ToolCloud, bool]:
    """The cloud with part labels, its own or (unlabelled, or ``resegment``) ``segment(auto=True)``'s, and
    whether it was segmented."""
    if cloud.labels is not None and not resegment:
        return cloud, False
    return cloud.replace(labels=segment(cloud, auto=True)), True


def resolve_mass(tool: LoadedTool, *, mass_kg: float | None = None, material: str | None = None) -> ToolMass:
    """The tool's mass, settled once: ``mass_kg`` (measured), a built-in's own unless a ``material`` is asked
    for, else the volume its points enclose times ``material``'s density (``mass.tool_mass``)."""
    return tool_mass(tool.cloud, mass_kg=mass_kg, material=material,
                     builtin_mass_kg=None if tool.builtin is None else tool.builtin.mass_kg)


def tool_pairs(tool: LoadedTool | ToolCloud, mass: ToolMass | None = None, *, density_kg_m3: float | None = None,
               grasp_label: int | None = None, action_label: int | None = None,
               grasp_point: Sequence[float] | None = None, action_point: Sequence[float] | None = None,
               resegment: bool = False, refit: bool = False, builtin_pair: bool = False,
               max_pairs: int | None = NATURAL_PAIRS, task: str = DEFAULT_TASK) -> ToolPairs:
    """Label the tool's cloud if needed, fit its parts once and position it for each pair worth trying.

    Labels: the cloud's own, else (or with ``resegment``) ``segment(auto=True)``.
    A part is chosen by label or as the part nearest a point (m, the cloud's
    frame); a built-in's own pair fills in what is not chosen when
    ``builtin_pair``. With both parts chosen only that pair is built, else the
    ``max_pairs`` most plausible (all when None) of the cloud made pairable (a
    one-part tool halved), as a person holds a tool for ``task``
    (``TaskSpec.holds_blades``). Parts: a built-in's own superquadrics unless
    ``refit`` or ``resegment``, else fitted (``model.fit_parts``). Mass: a
    resolved ``mass`` (:func:`resolve_mass`), or a ``density_kg_m3`` times the
    parts' volumes.
    """
    tool = tool if isinstance(tool, LoadedTool) else LoadedTool(tool)
    if (mass is None) == (density_kg_m3 is None):
        raise ToolInputError(tool.where, "give either a resolved mass or a density, not both or neither")
    keep_own = tool.builtin is not None and not resegment
    if keep_own and builtin_pair:
        grasp_label = tool.builtin.grasp_label if grasp_label is None and grasp_point is None else grasp_label
        action_label = tool.builtin.action_label if action_label is None and action_point is None else action_label
    if (grasp_label is None and grasp_point is None) != (action_label is None and action_point is None):
        raise ToolInputError(tool.where, "choose both the grasp and the action part, or neither")
    cloud, segmented = labelled(tool.cloud, resegment)  # after the checks: segmenting takes seconds
    if grasp_label is None and grasp_point is not None:
        grasp_label = nearest_part(cloud, grasp_point)
    if action_label is None and action_point is not None:
        action_label = nearest_part(cloud, action_point)
    if grasp_label is None:
        cloud = pairable(cloud)
    else:
        require_parts(tool.where, cloud.part_labels, grasp_label, action_label)
    parts, fits = (tool.own_parts, {}) if keep_own and not refit else fit_parts(cloud)
    if grasp_label is not None:
        pairs = [(grasp_label, action_label)]
    else:
        pairs = propose_pairs(cloud, max_pairs=max_pairs, holds_blades=task_spec(task).holds_blades)
    weight = {"mass_kg": mass.mass_kg} if mass is not None else {"density_kg_m3": density_kg_m3}
    models = {pair: build_tool_model(cloud, parts, pair[0], pair[1], **weight) for pair in pairs}
    return ToolPairs(cloud=cloud, models=models, part_fits=fits, segmented=segmented)


def base_model(spec: str | LoadedTool, *, grasp_label: int | None = None, action_label: int | None = None,
               material: str | None = None, mass_kg: float | None = None, n_points: int = BASE_POINTS,
               task: str = DEFAULT_TASK) -> ToolModel:
    """The positioned base tool of a variant design: a built-in (its parts, pair and mass; labels may be
    overridden) or a tool file (fitted, segmented first when unlabelled, held by its most plausible pair for
    ``task`` unless both labels are given), weighed by :func:`resolve_mass`. ``spec``: a name or path (loaded
    with ``n_points``), or a tool already loaded."""
    tool = spec if isinstance(spec, LoadedTool) else load(spec, n_points=n_points)
    mass = resolve_mass(tool, mass_kg=mass_kg, material=material)
    return tool_pairs(tool, mass, grasp_label=grasp_label, action_label=action_label, builtin_pair=True,
                      task=task).first_model

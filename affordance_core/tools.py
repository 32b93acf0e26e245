"""Built-in canonical tools, assembled from superquadric parts.

Each built-in stands upright in its own frame: the grasp part's axis on +Z
from the origin, the action part at the top, its working face towards +X
(the thesis' demo action vector). They are the embedded default when the
user gives no tool file, and export as labelled point clouds like a
segmented scan.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError
from affordance_core.intake import prepare_scan
from affordance_core.io import load_tool
from affordance_core.materials import density_kg_m3
from affordance_core.superquadric import Superquadric

# Part-frame rotations (columns: part x, y, z axes in the tool frame).
_Z_UP = np.eye(3)
_Z_ALONG_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # part z -> +X, part x -> -Z
_Z_ALONG_MINUS_X = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # part z -> -X, part x -> +Z


@dataclass(frozen=True)
class Part:
    """One labelled superquadric part of a built-in tool, of one material."""

    label: int
    name: str
    superquadric: Superquadric
    material: str
    open_above_m: float | None = None
    """An open part (a ladle's bowl): its surface above this height along its own z axis (m, in the part's
    frame) is its mouth and has no points. None: closed."""

    @property
    def density_kg_m3(self) -> float:
        return density_kg_m3(self.material)

    @property
    def mass_kg(self) -> float:
        return self.density_kg_m3 * self.superquadric.volume


@dataclass(frozen=True, eq=False)
class BuiltinTool:
    """A procedural tool: parts, which are grasp and action, and its mass.

    ``measured_mass_kg`` is set where the solid parts stand for a hollow or
    thin-walled real object (a frying pan's body): it then overrides the mass
    from the materials, scaling every density by one factor.
    """

    name: str
    description: str
    parts: tuple[Part, ...]
    grasp_label: int
    action_label: int
    measured_mass_kg: float | None = None

    def part(self, label: int) -> Part:
        for part in self.parts:
            if part.label == label:
                return part
        raise KeyError(label)

    @property
    def material_mass_kg(self) -> float:
        """Mass from part volumes and material densities, kg."""
        return float(sum(p.mass_kg for p in self.parts))

    @property
    def mass_kg(self) -> float:
        """The tool's mass, kg: the measured mass where given, else from the materials."""
        return self.measured_mass_kg if self.measured_mass_kg is not None else self.material_mass_kg

    @property
    def part_names(self) -> dict[int, str]:
        return {p.label: p.name for p in self.parts}

    @cached_property
    def _surface_area_m2(self) -> np.ndarray:
        return np.array([part.superquadric.surface_area_m2 for part in self.parts])

    def cloud(self, n_points: int = 30_000, seed: int = 0) -> ToolCloud:
        """Area-uniform samples of the tool's outer surface, labelled by part, with true normals.

        Surface of one part buried inside another is not outer surface, so it is
        dropped, as is an open part's mouth (``Part.open_above_m``); the
        remaining samples keep one density across parts.
        """
        if n_points <= 0:
            raise ToolInputError(self.name, f"n_points must be positive, got {n_points}")
        rng = np.random.default_rng(seed)
        share = self._surface_area_m2 / self._surface_area_m2.sum()
        oversample = 1.5
        while True:
            points, normals, labels = [], [], []
            for i, part in enumerate(self.parts):
                count = int(np.ceil(oversample * n_points * share[i]))
                sample = part.superquadric.sample_surface(count, seed=rng)
                dropped = np.zeros(len(sample), dtype=bool)  # the mouth of an open part, and what others bury
                if part.open_above_m is not None:
                    sq = part.superquadric
                    dropped |= (sample - sq.translation) @ sq.rotation[:, 2] > part.open_above_m
                for other in self.parts:
                    if other is not part:
                        dropped |= other.superquadric.contains(sample)
                sample = sample[~dropped]
                points.append(sample)
                normals.append(part.superquadric.surface_normals(sample))
                labels.append(np.full(len(sample), part.label))
            points, normals, labels = np.vstack(points), np.vstack(normals), np.concatenate(labels)
            if len(points) >= n_points:
                break
            oversample *= 2.0
        keep = np.sort(rng.choice(len(points), size=n_points, replace=False))
        return ToolCloud(points=points[keep], normals=normals[keep], labels=labels[keep],
                         name=self.name, source=f"built-in {self.name}")


def _claw_hammer() -> BuiltinTool:
    # A 16 oz claw hammer: hickory handle 29 cm, forged steel head 10 cm, curved claw.
    handle = Superquadric(0.0125, 0.016, 0.145, e1=0.3, e2=0.9, kx=-0.15, ky=-0.15,
                          rotation=_Z_UP, translation=[0.0, 0.0, 0.145])
    head = Superquadric(0.015, 0.012, 0.048, e1=0.25, e2=0.5, kx=0.1, ky=0.1,
                        rotation=_Z_ALONG_X, translation=[0.015, 0.0, 0.287])
    claw = Superquadric(0.006, 0.010, 0.032, e1=0.4, e2=0.5, kx=-0.5, ky=-0.3,
                        bend_k=9.0, bend_alpha=0.0,
                        rotation=_Z_ALONG_MINUS_X, translation=[-0.058, 0.0, 0.291])
    return BuiltinTool(
        name="hammer",
        description="claw hammer, 16 oz class: hickory handle, steel head and claw",
        parts=(Part(1, "handle", handle, "hickory"), Part(2, "head", head, "carbon_steel"),
               Part(3, "claw", claw, "carbon_steel")),
        grasp_label=1,
        action_label=2,
    )


def _pencil() -> BuiltinTool:
    # A standard wooden pencil: 7.2 mm across, 16 cm body, sharpened 2 cm cone.
    body = Superquadric(0.0036, 0.0036, 0.08, e1=0.15, e2=0.8,
                        rotation=_Z_UP, translation=[0.0, 0.0, 0.08])
    tip = Superquadric(0.0019, 0.0019, 0.0105, e1=0.2, e2=0.8, kx=-0.9, ky=-0.9,
                       rotation=_Z_UP, translation=[0.0, 0.0, 0.1695])
    return BuiltinTool(
        name="pencil",
        description="wooden pencil, 18 cm, sharpened",
        parts=(Part(1, "body", body, "cedar"), Part(2, "tip", tip, "cedar")),
        grasp_label=1,
        action_label=2,
    )


def _frying_pan() -> BuiltinTool:
    # A 24 cm carbon-steel frying pan, held by its handle with the pan's base facing +X.
    handle = Superquadric(0.007, 0.012, 0.095, e1=0.3, e2=0.6,
                          rotation=_Z_UP, translation=[0.0, 0.0, 0.095])
    pan = Superquadric(0.12, 0.12, 0.022, e1=0.3, e2=1.0,
                       rotation=_Z_ALONG_X, translation=[0.0, 0.0, 0.305])
    return BuiltinTool(
        name="fryingpan",
        description="frying pan, 24 cm, carbon steel; its solid body stands for the thin-walled pan",
        parts=(Part(1, "handle", handle, "carbon_steel"), Part(2, "pan", pan, "carbon_steel")),
        grasp_label=1,
        action_label=2,
        measured_mass_kg=1.2,
    )


def _spatula() -> BuiltinTool:
    # A nylon pancake turner: a wooden handle 12 cm, a blade 10 x 7.5 cm and 2.5 mm thick in line with it, its
    # face towards +X. (A 1.5 mm steel blade is as real, but its two faces lie within one normal-estimation
    # neighbourhood: 4% of its estimated normals point inwards.)
    handle = Superquadric(0.008, 0.012, 0.06, e1=0.3, e2=0.6, rotation=_Z_UP, translation=[0.0, 0.0, 0.06])
    blade = Superquadric(0.00125, 0.0375, 0.05, e1=0.1, e2=0.3, rotation=_Z_UP, translation=[0.0, 0.0, 0.17])
    return BuiltinTool(
        name="spatula",
        description="pancake turner, 22 cm: wooden handle, thin nylon blade 10 x 7.5 cm",
        parts=(Part(1, "handle", handle, "wood"), Part(2, "blade", blade, "plastic")),
        grasp_label=1,
        action_label=2,
    )


def _ladle() -> BuiltinTool:
    # A 33 cm stainless soup ladle: a handle 24 cm long, 2 cm wide and 8 mm thick (a moulded grip; a 2 mm strip's
    # two faces would lie within one normal-estimation neighbourhood), and a round bowl 9 cm across and 4 cm deep,
    # open towards +X, its rim meeting the handle's end, so that held level the bowl hangs below the hand. Its
    # depth, the bowl's shortest semi-axis, is what positioning turns towards +X (a sphere would leave it a tie).
    handle = Superquadric(0.004, 0.01, 0.12, e1=0.3, e2=0.5, rotation=_Z_UP, translation=[0.0, 0.0, 0.12])
    bowl = Superquadric(0.045, 0.045, 0.04, e1=1.0, e2=1.0, rotation=_Z_ALONG_X, translation=[0.0, 0.0, 0.28])
    return BuiltinTool(
        name="ladle",
        description="soup ladle, 33 cm, stainless steel: a bowl 9 cm across; its solid parts stand for the thin "
                    "steel",
        parts=(Part(1, "handle", handle, "stainless_steel"),
               Part(2, "bowl", bowl, "stainless_steel", open_above_m=0.0)),
        grasp_label=1,
        action_label=2,
        measured_mass_kg=0.2,
    )


BUILTIN_TOOLS: dict[str, BuiltinTool] = {tool.name: tool for tool in (_claw_hammer(), _pencil(), _frying_pan(),
                                                                      _spatula(), _ladle())}
"""The built-in tools by name: ``hammer``, ``pencil``, ``fryingpan``, ``spatula`` (the canonical tool for lifting a
pancake), ``ladle`` (for scooping grains)."""


def builtin_tool(name: str) -> BuiltinTool:
    """A built-in tool by name; unknown names raise ``ToolInputError``."""
    try:
        return BUILTIN_TOOLS[name.lower()]
    except KeyError:
        raise ToolInputError(name, f"no built-in tool of that name (built-ins: {', '.join(BUILTIN_TOOLS)})") from None


def resolve_tool(spec: str, *, n_points: int = 30_000, seed: int = 0, units: str = "m",
                 scale: float | None = None, how: str = "rerun with {fix}") -> ToolCloud:
    """A built-in tool's cloud by name, or a tool file loaded by path and taken in as a scan.

    A file's coordinates are in ``units`` (m, cm, mm) or ``scale`` metres per unit; its far
    outliers and a table left under the tool are cut, each with a ``ToolDataWarning``, and a size
    no hand tool has is refused naming the likely unit (``how``: the advice, with ``{fix}`` the
    option to give; see :func:`affordance_core.intake.prepare_scan`). Built-ins are in metres.
    """
    if spec.lower() in BUILTIN_TOOLS:
        if units != "m" or scale is not None:
            raise ToolInputError(spec, "a built-in tool is in metres; units and scale apply to tool files")
        return BUILTIN_TOOLS[spec.lower()].cloud(n_points=n_points, seed=seed)
    return prepare_scan(load_tool(spec, n_points=n_points, seed=seed), units=units, scale=scale, how=how)

"""Options and helpers the commands share: how TOOL is named, loaded and weighed, and the common flags.

The core is imported inside the helpers: `affordance --help` must not wait for scipy.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import click

from affordance_core.errors import ToolDataWarning
from affordance_core.materials import DEFAULT_MATERIAL
from affordance_core.task import DEFAULT_TASK, TASK_MODULES

TOOL_HELP = "a built-in tool name (hammer, pencil, fryingpan, spatula, ladle) or a tool file (.ply .pcd .obj .stl .off)"


def stacked(*decorators):
    """The decorators applied as if written one above the other, in this order."""
    def apply(command):
        for decorator in reversed(decorators):
            command = decorator(command)
        return command
    return apply


def points_option(default: int = 30_000, help: str = "samples for built-ins and mesh files", **kwargs):
    return click.option("--points", default=default, show_default=True, help=help, **kwargs)


def json_option(help: str = "print one JSON object"):
    return click.option("--json", "as_json", is_flag=True, help=help)


task_option = click.option("--task", "task_name", type=click.Choice(list(TASK_MODULES)), default=DEFAULT_TASK,
                           show_default=True, help="what the tool is asked to do (`affordance tasks` lists them)")
store_option = click.option("--store", type=click.Path(file_okay=False, path_type=Path),
                            help="store root (default: $AFFORDANCE_HOME, else ~/.affordance)")
resegment_option = click.option("--resegment", is_flag=True, help="ignore the file's part labels and segment it")
predictor_names_option = click.option("--predictor", "names", multiple=True,
                                      help="predictor name (repeatable; default: hammering's shipped ones, "
                                           "another task's MB+IM)")
trials_option = click.option("--trials", "n_trials", default=10, show_default=True, type=click.IntRange(1, 1000))
units_options = stacked(
    click.option("--units", type=click.Choice(["m", "cm", "mm"]), default="m", show_default=True,
                 help="unit of the tool file's coordinates"),
    click.option("--scale", "scale", type=float, help="metres per unit of the tool file's coordinates (instead of --units)"),
)
"""``--units`` and ``--scale``: what a tool file's coordinates are in (scanners write mm or cm too)."""
mass_options = stacked(
    click.option("--mass", "mass_kg", type=float, help="measured mass, kg (sets the density)"),
    click.option("--material", help=f"material for the density (default: the built-in's own mass, else "
                                    f"{DEFAULT_MATERIAL})"),
)


def label_options(grasp_help: str = "label of the part held", action_help: str = "label of the part that strikes"):
    return stacked(click.option("--grasp-label", type=int, help=grasp_help),
                   click.option("--action-label", type=int, help=action_help))


def load_tool(tool: str, points: int, seed: int = 0, units: str = "m", scale: float | None = None,
              how: str = "rerun with {fix}"):
    """TOOL, loaded once (``assembly.LoadedTool``): a built-in, or a file in ``units`` (or ``scale`` m per
    unit) taken in as a scan (far outliers and a table under the tool cut with a warning, a size no hand
    tool has refused)."""
    from affordance_core.assembly import load
    from affordance_core.tools import BUILTIN_TOOLS

    if (units != "m" or scale is not None) and tool.lower() in BUILTIN_TOOLS:
        raise click.UsageError("--units and --scale apply to tool files; the built-in tools are in metres")
    return load(tool, n_points=points, seed=seed, units=units, scale=scale, how=how)


def tool_mass(loaded, mass_kg: float | None, material: str | None):
    """The tool's ``mass.ToolMass`` (``assembly.resolve_mass``); a guessed one is warned about, naming the file."""
    from affordance_core.assembly import resolve_mass

    if mass_kg is not None and material is not None:
        raise click.UsageError("give --mass or --material, not both")
    mass = resolve_mass(loaded, mass_kg=mass_kg, material=material)
    if mass.guessed:
        warnings.warn(f"{loaded.where}: no measured mass given; {mass.mass_kg:.3f} kg is a guess "
                      f"({mass.source.removeprefix('guessed: ')}); give --mass for a measured one", ToolDataWarning)
    return mass


def point(value: str | None, option: str) -> tuple[float, float, float] | None:
    """``x,y,z`` in metres, or None."""
    if value is None:
        return None
    try:
        x, y, z = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected x,y,z in metres, got '{value}'", param_hint=option) from None
    return x, y, z


def emit(result: dict, as_json: bool, printer) -> None:
    """A command's result: one JSON object, or ``printer(result)``'s lines."""
    if as_json:
        click.echo(json.dumps(result))
    else:
        printer(result)


def both_labels_or_neither(grasp_label: int | None, action_label: int | None) -> None:
    if (grasp_label is None) != (action_label is None):
        raise click.UsageError("give both --grasp-label and --action-label, or neither")

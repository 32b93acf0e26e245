"""The ``affordance`` command line: one entry point, one subcommand per job.

Bad input prints one line, ``error: <file>: <problem>``, and exits with 2.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import click

from affordance_core.errors import ToolInputError

TOOL_HELP = "a built-in tool name (hammer, pencil, fryingpan) or a tool file (.ply .pcd .obj .stl .off)"


class _Cli(click.Group):
    """A click group that turns user errors into one line and exit status 2."""

    def main(self, *args, **kwargs):
        kwargs["standalone_mode"] = False
        warnings.showwarning = _one_line_warning
        try:
            return super().main(*args, **kwargs)
        except ToolInputError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)
        except click.exceptions.Exit as err:
            sys.exit(err.exit_code)
        except click.ClickException as err:
            err.show()
            sys.exit(2 if isinstance(err, click.UsageError) else err.exit_code)
        except click.exceptions.Abort:
            click.echo("aborted", err=True)
            sys.exit(1)
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            click.echo(f"error: {where}{err.strerror or err}", err=True)
            sys.exit(2)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {message}", err=True)


@click.group(cls=_Cli, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="affordance-factory")
def cli() -> None:
    """Affordance Factory: how well can a tool hammer a nail, from its 3D shape."""


def _load(tool: str, points: int, seed: int = 0):
    from affordance_core.tools import resolve_tool

    return resolve_tool(tool, n_points=points, seed=seed)


def _builtin_or_none(tool: str):
    from affordance_core.tools import BUILTIN_TOOLS

    return BUILTIN_TOOLS.get(tool.lower())


def _tool_summary(tool: str, points: int) -> dict:
    cloud = _load(tool, points)
    builtin = _builtin_or_none(tool)
    lo, hi = cloud.points.min(axis=0), cloud.points.max(axis=0)
    summary = {
        "tool": cloud.name,
        "source": cloud.source,
        "points": len(cloud),
        "has_normals": cloud.normals is not None,
        "extent_m": (hi - lo).round(6).tolist(),
        "parts": [],
    }
    for label in cloud.part_labels:
        part_points = cloud.points[cloud.labels == label]
        entry = {
            "label": int(label),
            "points": int(len(part_points)),
            "extent_m": (part_points.max(axis=0) - part_points.min(axis=0)).round(6).tolist(),
            "centroid_m": part_points.mean(axis=0).round(6).tolist(),
        }
        if builtin is not None:
            part = builtin.part(int(label))
            sq = part.superquadric
            entry.update(
                name=part.name,
                material=part.material,
                mass_kg=round(part.mass_kg, 6),
                superquadric={k: round(getattr(sq, k), 6) for k in ("a1", "a2", "a3", "e1", "e2", "kx", "ky",
                                                                      "bend_k", "bend_alpha")},
            )
        summary["parts"].append(entry)
    if builtin is not None:
        summary.update(description=builtin.description, mass_kg=round(builtin.mass_kg, 6),
                       grasp_label=builtin.grasp_label, action_label=builtin.action_label)
    return summary


@cli.command(help=f"Describe TOOL: points, size and its parts. TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def info(tool: str, points: int, as_json: bool) -> None:
    summary = _tool_summary(tool, points)
    if as_json:
        click.echo(json.dumps(summary))
        return
    ex = summary["extent_m"]
    click.echo(f"{summary['tool']}  ({summary['source']})")
    if "description" in summary:
        click.echo(f"  {summary['description']}")
        click.echo(f"  mass {summary['mass_kg']:.3f} kg; grasp part {summary['grasp_label']}, "
                   f"action part {summary['action_label']}")
    click.echo(f"  {summary['points']} points, {'with' if summary['has_normals'] else 'no'} normals, "
               f"extent {ex[0] * 100:.1f} x {ex[1] * 100:.1f} x {ex[2] * 100:.1f} cm")
    if not summary["parts"]:
        click.echo("  no part labels (unsegmented)")
    for part in summary["parts"]:
        pe = part["extent_m"]
        line = (f"  part {part['label']:>2}{' ' + part['name'] if 'name' in part else '':<8} {part['points']:>6} points, "
                f"extent {pe[0] * 100:.1f} x {pe[1] * 100:.1f} x {pe[2] * 100:.1f} cm")
        if "superquadric" in part:
            sq = part["superquadric"]
            line += (f"; {part['material']} {part['mass_kg'] * 1000:.1f} g; superquadric a=({sq['a1'] * 100:.2f}, "
                     f"{sq['a2'] * 100:.2f}, {sq['a3'] * 100:.2f}) cm e=({sq['e1']:.2f}, {sq['e2']:.2f}) "
                     f"K=({sq['kx']:.2f}, {sq['ky']:.2f})")
            if sq["bend_k"]:
                line += f" bend {sq['bend_k']:.1f}/m"
        click.echo(line)


@cli.command(help=f"Draw TOOL coloured by part into a PNG (headless). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="PNG to write")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@click.option("--elev", default=None, type=float, help="view elevation, degrees")
@click.option("--azim", default=None, type=float, help="view azimuth, degrees")
def show(tool: str, out: Path, points: int, elev: float | None, azim: float | None) -> None:
    from affordance_core import render

    if out.suffix.lower() != ".png":
        raise ToolInputError(out, "the picture must be a .png file")
    cloud = _load(tool, points)
    builtin = _builtin_or_none(tool)
    render.render_tool_png(
        cloud, out,
        part_names=builtin.part_names if builtin else None,
        elevation_deg=render.VIEW_ELEVATION_DEG if elev is None else elev,
        azimuth_deg=render.VIEW_AZIMUTH_DEG if azim is None else azim,
    )
    click.echo(f"wrote {out}")


@cli.command(help=f"Write TOOL as a labelled binary PLY (x y z, nx ny nz, segm). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="PLY to write")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@click.option("--seed", default=0, show_default=True, help="sampling seed")
def export(tool: str, out: Path, points: int, seed: int) -> None:
    from affordance_core.io import save_ply

    if out.suffix.lower() != ".ply":
        raise ToolInputError(out, "the export must be a .ply file")
    cloud = _load(tool, points, seed)
    save_ply(cloud, out)
    click.echo(f"wrote {out} ({len(cloud)} points, {len(cloud.part_labels)} parts)")


@cli.command("tools")
def list_tools() -> None:
    """List the built-in tools."""
    from affordance_core.tools import BUILTIN_TOOLS

    for name, tool in BUILTIN_TOOLS.items():
        parts = ", ".join(f"{p.label} {p.name}" for p in tool.parts)
        click.echo(f"{name:<10} {tool.mass_kg:6.3f} kg  parts: {parts}  - {tool.description}")


def main() -> None:
    cli()


if __name__ == "__main__":
    main()

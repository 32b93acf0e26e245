"""Commands on one tool's shape: describe it, list the built-ins, draw it, export it, segment it, fit it."""

from __future__ import annotations

from pathlib import Path

import click

from affordance.cli.app import cli
from affordance.cli.options import (TOOL_HELP, emit, json_option, label_options, load_tool, mass_options, point,
                                    points_option, resegment_option, tool_mass, units_options)
from affordance_core.errors import ToolInputError


def _tool_summary(tool: str, points: int, units: str = "m", scale: float | None = None) -> dict:
    loaded = load_tool(tool, points, units=units, scale=scale)
    cloud, builtin = loaded.cloud, loaded.builtin
    lo, hi = cloud.points.min(axis=0), cloud.points.max(axis=0)
    summary = {"tool": cloud.name, "source": cloud.source, "points": len(cloud), "has_normals": cloud.normals is not None,
               "extent_m": (hi - lo).round(6).tolist(), "parts": []}
    for label in cloud.part_labels:
        part_points = cloud.points[cloud.labels == label]
        entry = {"label": int(label), "points": int(len(part_points)),
                 "extent_m": (part_points.max(axis=0) - part_points.min(axis=0)).round(6).tolist(),
                 "centroid_m": part_points.mean(axis=0).round(6).tolist()}
        if builtin is not None:
            part = builtin.part(int(label))
            entry.update(name=part.name, material=part.material, mass_kg=round(part.mass_kg, 6),
                         superquadric={k: round(v, 6) for k, v in part.superquadric.parameters().items()})
        summary["parts"].append(entry)
    if builtin is not None:
        summary.update(description=builtin.description, mass_kg=round(builtin.mass_kg, 6),
                       grasp_label=builtin.grasp_label, action_label=builtin.action_label)
    return summary


def _print_summary(summary: dict) -> None:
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


@cli.command(help=f"Describe TOOL: points, size and its parts. TOOL is {TOOL_HELP}.")
@click.argument("tool")
@points_option()
@units_options
@json_option()
def info(tool: str, points: int, units: str, scale: float | None, as_json: bool) -> None:
    summary = _tool_summary(tool, points, units, scale)
    emit(summary, as_json, _print_summary)


@cli.command("tasks")
@json_option()
def list_tasks(as_json: bool) -> None:
    """List the tasks a tool can be simulated for: outcome, unit, how its trials are scored, category edges."""
    from affordance_core.task import TASK_MODULES, get_task

    tasks = [get_task(name).to_dict() for name in TASK_MODULES]
    emit({"tasks": tasks}, as_json, lambda payload: [
        click.echo(f"{t['name']}: {t['summary']} ({t['outcome']}, {t['unit']}); categories of the trials' "
                   f"{t['aggregate']}: {t['categories']}")
        for t in payload["tasks"]])


@cli.command("tools")
def list_tools() -> None:
    """List the built-in tools."""
    from affordance_core.tools import BUILTIN_TOOLS

    for name, tool in BUILTIN_TOOLS.items():
        parts = ", ".join(f"{p.label} {p.name}" for p in tool.parts)
        click.echo(f"{name:<10} {tool.mass_kg:6.3f} kg  parts: {parts}  - {tool.description}")


@cli.command(help=f"Draw TOOL coloured by part into a PNG (headless). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="PNG to write")
@click.option("--fit", "draw_fit", is_flag=True, help="fit a superquadric to every part and draw it over the points")
@points_option()
@click.option("--elev", default=None, type=float, help="view elevation, degrees (default: along the thinnest axis)")
@click.option("--azim", default=None, type=float, help="view azimuth, degrees")
@resegment_option
@units_options
def show(tool: str, out: Path, draw_fit: bool, points: int, elev: float | None, azim: float | None,
         resegment: bool, units: str, scale: float | None) -> None:
    from affordance_core import render
    from affordance_core.assembly import labelled
    from affordance_core.model import fit_parts

    if out.suffix.lower() != ".png":
        raise ToolInputError(out, "the picture must be a .png file")
    loaded = load_tool(tool, points, units=units, scale=scale)
    builtin = None if resegment else loaded.builtin
    cloud = labelled(loaded.cloud, resegment)[0] if draw_fit or resegment else loaded.cloud
    superquadrics, title = (), None
    if draw_fit:
        fitted, fits = fit_parts(cloud)
        superquadrics = list(fitted.items())
        poor = [str(label) for label, fit in fits.items() if fit.poor]
        title = f"{cloud.name}: {len(fitted)} fitted superquadrics" + (f" (poor fit: part {', '.join(poor)})" if poor else "")
    render.render_tool_png(cloud, out, part_names=builtin.part_names if builtin else None, superquadrics=superquadrics,
                           title=title, elevation_deg=elev, azimuth_deg=azim)
    click.echo(f"wrote {out}")


@cli.command(help=f"Write TOOL as a labelled binary PLY (x y z, nx ny nz, segm). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="PLY to write")
@points_option()
@click.option("--seed", default=0, show_default=True, help="sampling seed")
@units_options
def export(tool: str, out: Path, points: int, seed: int, units: str, scale: float | None) -> None:
    from affordance_core.io import save_ply

    if out.suffix.lower() != ".ply":
        raise ToolInputError(out, "the export must be a .ply file")
    cloud = load_tool(tool, points, seed, units, scale).cloud
    save_ply(cloud, out)
    click.echo(f"wrote {out} ({len(cloud)} points, {len(cloud.part_labels)} parts)")


@cli.command(help=f"Segment TOOL into parts from its geometry (CPC-style: supervoxels, concave boundaries, "
                  f"planar cuts) and write a PLY with a segm label per point. TOOL is {TOOL_HELP}; its own "
                  f"labels are ignored.")
@click.argument("tool")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="PLY to write")
@click.option("--png", "png", type=click.Path(dir_okay=False, path_type=Path), help="also draw the parts here")
@click.option("--auto", "auto", is_flag=True, help="search the parameters for 2-4 meaningful parts")
@click.option("--voxel", "voxel_m", type=float, help="voxel resolution, m (default: from the tool's size)")
@click.option("--seed", "seed_m", type=float, help="supervoxel seed resolution, m (default: from the voxel)")
@click.option("--concavity-tolerance", "concavity_tolerance_deg", type=float, help="degrees")
@click.option("--min-cut-score", type=float, help="least share of concave edges along a cut")
@click.option("--max-cuts", type=click.IntRange(0, 100), help="most planar cuts")
@click.option("--min-segment-points", type=click.IntRange(0, 10_000_000), help="smaller segments merge (0: 2% of the points)")
@points_option()
@units_options
def segment(tool: str, out: Path, png: Path | None, auto: bool, points: int, units: str, scale: float | None,
            **params) -> None:
    from affordance_core.io import save_ply
    from affordance_core.segmentation import segment as segment_labels

    if out.suffix.lower() != ".ply":
        raise ToolInputError(out, "the labelled cloud must be a .ply file")
    if png is not None and png.suffix.lower() != ".png":
        raise ToolInputError(png, "the picture must be a .png file")
    overrides = {k: v for k, v in params.items() if v is not None}
    if auto and overrides:
        raise click.UsageError("--auto searches the parameters itself; give it no parameter options")
    cloud = load_tool(tool, points, units=units, scale=scale).cloud
    try:
        labels = segment_labels(cloud, auto=auto, **overrides)
    except ToolInputError:
        raise  # one line naming the file, as every command's bad input
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    labelled = cloud.replace(labels=labels)
    save_ply(labelled, out)
    sizes = ", ".join(f"{int(label)}: {int((labels == label).sum())}" for label in labelled.part_labels)
    click.echo(f"wrote {out}: {len(labelled.part_labels)} parts (points per part {sizes})")
    if png is not None:
        from affordance_core import render

        render.render_tool_png(labelled, png, title=f"{cloud.name}: {len(labelled.part_labels)} segments")
        click.echo(f"wrote {png}")


def _fit_result(fitted, mass) -> dict:
    from affordance_core.model import x_offset_m
    from affordance_core.superquadric import SHAPE_FIELDS

    model = fitted.first_model
    parts = [fitted.part_fits[label].to_dict()
             | {"superquadric": sq.parameters(SHAPE_FIELDS) | {"rotation": sq.rotation.tolist(),
                                                              "translation": sq.translation.tolist()},
                "volume_m3": sq.volume}
             for label, sq in model.parts.items()]
    return {"tool": model.name, "parts": parts, "grasp_part": model.grasp_label, "action_part": model.action_label,
            "model_vector": model.named_vector, "inertia": model.principal_inertia_kg_m2.tolist(),
            **mass.to_dict(), "mass_kg": model.mass_kg, "density_kg_m3": model.density_kg_m3,
            "center_of_mass": model.center_of_mass_m.tolist(), "x_offset_m": x_offset_m(model)}


def _print_fit(result: dict) -> None:
    from affordance_core.model import VECTOR_NAMES

    grasp, action = result["grasp_part"], result["action_part"]
    click.echo(f"{result['tool']}: grasp part {grasp}, action part {action} "
               f"(positioned: grasp on +Z, action towards +X, base at the origin)")
    for part in result["parts"]:
        sq = part["superquadric"]
        role = {grasp: " grasp ", action: " action"}.get(part["label"], "       ")
        flag = "  POOR FIT" if part["poor_fit"] else ""
        click.echo(f"  part {part['label']:>2}{role} {part['points']:>6} pts  a=({sq['a1'] * 100:.2f}, "
                   f"{sq['a2'] * 100:.2f}, {sq['a3'] * 100:.2f}) cm  e=({sq['e1']:.2f}, {sq['e2']:.2f})  "
                   f"K=({sq['kx']:.2f}, {sq['ky']:.2f})  residual {part['residual_m'] * 1000:.2f} mm "
                   f"({part['relative_residual']:.1%}), inliers {part['inlier_fraction']:.0%}, "
                   f"coverage {part['coverage']:.0%}{flag}")
    click.echo("  model vector:")
    for name in VECTOR_NAMES:
        unit = "rad" if name.startswith("angle") else ("" if name[0] in "ek" else "m")
        click.echo(f"    {name:<14} {result['model_vector'][name]:10.5f} {unit}")
    click.echo(f"  mass {result['mass_kg']:.4f} kg ({result['mass_source']}; density {result['density_kg_m3']:.0f} kg/m^3)")
    click.echo(f"  centre of mass ({', '.join(f'{c:.4f}' for c in result['center_of_mass'])}) m")
    click.echo(f"  principal inertia ({', '.join(f'{i:.3e}' for i in result['inertia'])}) kg*m^2")


@cli.command(help=f"Fit superquadrics to TOOL's parts and print its model: the 10-vector, inertia, mass, "
                  f"centre of mass. TOOL is {TOOL_HELP}; a file must carry part labels.")
@click.argument("tool")
@label_options()
@click.option("--grasp-point", help="x,y,z (m): the grasp part is the part nearest to it")
@click.option("--action-point", help="x,y,z (m): the action part is the part nearest to it")
@mass_options
@resegment_option
@points_option()
@units_options
@json_option()
def fit(tool: str, grasp_label: int | None, action_label: int | None, grasp_point: str | None,
        action_point: str | None, mass_kg: float | None, material: str | None, resegment: bool, points: int,
        units: str, scale: float | None, as_json: bool) -> None:
    from affordance_core.assembly import tool_pairs

    if grasp_label is not None and grasp_point is not None or action_label is not None and action_point is not None:
        raise click.UsageError("choose each part by label or by point, not both")
    loaded = load_tool(tool, points, units=units, scale=scale)
    mass = tool_mass(loaded, mass_kg, material)
    # Every part fitted, a built-in's too; without a choice, a built-in's own pair, else the most plausible.
    fitted = tool_pairs(loaded, mass, grasp_label=grasp_label, action_label=action_label,
                        grasp_point=point(grasp_point, "--grasp-point"), action_point=point(action_point, "--action-point"),
                        resegment=resegment, refit=True, builtin_pair=True)
    result = _fit_result(fitted, mass)
    emit(result, as_json, _print_fit)

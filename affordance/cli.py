"""The ``affordance`` command line: one entry point, one subcommand per job.

Bad input prints one line, ``error: <file>: <problem>``, and exits with 2. A
command that ran but did not do all of its job (variants or tools that failed)
says so in one line and exits with 1. Ctrl-C exits with 130, SIGTERM with 143.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
import warnings
from pathlib import Path

import click

from affordance_core.cloud import require_parts
from affordance_core.errors import ToolInputError
from flows.configure import configure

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
        except _Failed as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(1)
        except _Interrupted as err:
            click.echo(f"interrupted ({err}): what was written is kept; the same command again completes it",
                       err=True)
            sys.exit(128 + err.signum)
        except click.exceptions.Exit as err:
            sys.exit(err.exit_code)
        except click.ClickException as err:
            err.show()
            sys.exit(2 if isinstance(err, click.UsageError) else err.exit_code)
        except click.exceptions.Abort as err:
            if isinstance(err.__context__, KeyboardInterrupt):  # click turns Ctrl-C into Abort
                click.echo("interrupted", err=True)
                sys.exit(128 + signal.SIGINT)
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
    configure(quiet=True)


def _load(tool: str, points: int, seed: int = 0, units: str = "m", scale: float | None = None,
          how: str = "rerun with {fix}"):
    """TOOL, loaded once (``assembly.LoadedTool``): a built-in, or a file in ``units`` (or ``scale`` m per
    unit) taken in as a scan (far outliers and a table under the tool cut with a warning, a size no hand
    tool has refused)."""
    from affordance_core.assembly import load
    from affordance_core.tools import BUILTIN_TOOLS

    if (units != "m" or scale is not None) and tool.lower() in BUILTIN_TOOLS:
        raise click.UsageError("--units and --scale apply to tool files; the built-in tools are in metres")
    return load(tool, n_points=points, seed=seed, units=units, scale=scale, how=how)


def _units_options(command):
    """``--units`` and ``--scale``: what a tool file's coordinates are in (scanners write mm or cm too)."""
    command = click.option("--scale", "scale", type=float,
                           help="metres per unit of the tool file's coordinates (instead of --units)")(command)
    return click.option("--units", type=click.Choice(["m", "cm", "mm"]), default="m", show_default=True,
                        help="unit of the tool file's coordinates")(command)


class _InputErrorRecords(logging.Filter):
    """Drops Prefect's records of a run that failed on bad input (``ToolInputError``): their tracebacks
    would bury the one line the command prints for it. Any other failure keeps its traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], ToolInputError):
            return False
        return "ToolInputError" not in record.getMessage()


class _Failed(Exception):
    """The command ran, but did not do all of its job: one line, exit status 1."""


def _run_flow(flow, *args, **kwargs):
    """Run a Prefect flow as a command does: against the configured server, else an ephemeral one of its own
    (in its own session, stopped at the end: a signal to the command's process group cannot kill it first).
    Ctrl-C and SIGTERM interrupt the flow, which keeps what it wrote; the command exits 130 or 143."""
    from prefect.exceptions import TerminationSignal

    from flows.server import prefect_api

    for name in ("prefect.flow_runs", "prefect.task_runs"):
        logging.getLogger(name).addFilter(_InputErrorRecords())
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        # why SIGINT too: a shell starts a background job with SIGINT ignored, and Python keeps it so
        handlers = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
                    signal.SIGTERM: signal.signal(signal.SIGTERM, _terminate)}
    try:
        with prefect_api():
            return flow(*args, **kwargs)
    except TerminationSignal as err:
        raise _Interrupted(err.signal) from None
    except KeyboardInterrupt:
        raise _Interrupted(signal.SIGINT) from None
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)


class _Interrupted(Exception):
    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _terminate(signum, frame) -> None:
    from prefect.exceptions import TerminationSignal

    raise TerminationSignal(signum)


_STORE_OPTION = click.option("--store", type=click.Path(file_okay=False, path_type=Path),
                             help="store root (default: $AFFORDANCE_HOME, else ~/.affordance)")


def _tool_summary(tool: str, points: int, units: str = "m", scale: float | None = None) -> dict:
    loaded = _load(tool, points, units=units, scale=scale)
    cloud, builtin = loaded.cloud, loaded.builtin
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
@_units_options
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def info(tool: str, points: int, units: str, scale: float | None, as_json: bool) -> None:
    summary = _tool_summary(tool, points, units, scale)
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
@click.option("--fit", "draw_fit", is_flag=True, help="fit a superquadric to every part and draw it over the points")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@click.option("--elev", default=None, type=float, help="view elevation, degrees (default: along the thinnest axis)")
@click.option("--azim", default=None, type=float, help="view azimuth, degrees")
@click.option("--resegment", is_flag=True, help="ignore the file's part labels and segment it")
@_units_options
def show(tool: str, out: Path, draw_fit: bool, points: int, elev: float | None, azim: float | None,
         resegment: bool, units: str, scale: float | None) -> None:
    from affordance_core import render

    if out.suffix.lower() != ".png":
        raise ToolInputError(out, "the picture must be a .png file")
    from affordance_core.assembly import labelled

    loaded = _load(tool, points, units=units, scale=scale)
    builtin = None if resegment else loaded.builtin
    cloud = labelled(loaded.cloud, resegment)[0] if draw_fit or resegment else loaded.cloud
    superquadrics, title = (), None
    if draw_fit:
        from affordance_core.model import fit_parts

        fitted, fits = fit_parts(cloud)
        superquadrics = list(fitted.items())
        poor = [str(label) for label, fit in fits.items() if fit.poor]
        title = (f"{cloud.name}: {len(fitted)} fitted superquadrics"
                 + (f" (poor fit: part {', '.join(poor)})" if poor else ""))
    render.render_tool_png(
        cloud, out,
        part_names=builtin.part_names if builtin else None,
        superquadrics=superquadrics,
        title=title,
        elevation_deg=elev,
        azimuth_deg=azim,
    )
    click.echo(f"wrote {out}")


def _mass(loaded, mass_kg: float | None, material: str | None):
    """The tool's ``mass.ToolMass`` (``assembly.resolve_mass``); a guessed one is warned about, naming the file."""
    from affordance_core.assembly import resolve_mass
    from affordance_core.errors import ToolDataWarning

    if mass_kg is not None and material is not None:
        raise click.UsageError("give --mass or --material, not both")
    mass = resolve_mass(loaded, mass_kg=mass_kg, material=material)
    if mass.guessed:
        warnings.warn(f"{loaded.where}: no measured mass given; {mass.mass_kg:.3f} kg is a guess "
                      f"({mass.source.removeprefix('guessed: ')}); give --mass for a measured one", ToolDataWarning)
    return mass


def _point(value: str | None, option: str) -> tuple[float, float, float] | None:
    if value is None:
        return None
    try:
        x, y, z = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected x,y,z in metres, got '{value}'", param_hint=option) from None
    return x, y, z


@cli.command(help=f"Fit superquadrics to TOOL's parts and print its model: the 10-vector, inertia, mass, "
                  f"centre of mass. TOOL is {TOOL_HELP}; a file must carry part labels.")
@click.argument("tool")
@click.option("--grasp-label", type=int, help="label of the part held")
@click.option("--action-label", type=int, help="label of the part that strikes")
@click.option("--grasp-point", help="x,y,z (m): the grasp part is the part nearest to it")
@click.option("--action-point", help="x,y,z (m): the action part is the part nearest to it")
@click.option("--mass", "mass_kg", type=float, help="measured mass, kg (sets the density)")
@click.option("--material", help="material for the density (default: the built-in's own mass, else stainless_steel)")
@click.option("--resegment", is_flag=True, help="ignore the file's part labels and segment it")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@_units_options
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def fit(tool: str, grasp_label: int | None, action_label: int | None, grasp_point: str | None,
        action_point: str | None, mass_kg: float | None, material: str | None, resegment: bool, points: int,
        units: str, scale: float | None, as_json: bool) -> None:
    from affordance_core.assembly import tool_pairs
    from affordance_core.model import VECTOR_NAMES, x_offset_m

    if grasp_label is not None and grasp_point is not None or action_label is not None and action_point is not None:
        raise click.UsageError("choose each part by label or by point, not both")
    loaded = _load(tool, points, units=units, scale=scale)
    mass = _mass(loaded, mass_kg, material)
    # Every part fitted, a built-in's too; without a choice, a built-in's own pair, else the most plausible.
    fitted = tool_pairs(loaded, mass, grasp_label=grasp_label, action_label=action_label,
                        grasp_point=_point(grasp_point, "--grasp-point"),
                        action_point=_point(action_point, "--action-point"),
                        resegment=resegment, refit=True, builtin_pair=True)
    model = fitted.first_model
    parts = []
    for label, sq in model.parts.items():
        quality = fitted.part_fits[label]
        parts.append({
            "label": label,
            "points": quality.n_points,
            "superquadric": {k: getattr(sq, k) for k in ("a1", "a2", "a3", "e1", "e2", "kx", "ky")}
                            | {"rotation": sq.rotation.tolist(), "translation": sq.translation.tolist()},
            "volume_m3": sq.volume,
            "residual_m": quality.residual_m,
            "relative_residual": quality.relative_residual,
            "inlier_fraction": quality.inlier_fraction,
            "coverage": quality.coverage,
            "poor_fit": quality.poor,
        })
    result = {
        "tool": model.name,
        "parts": parts,
        "grasp_part": model.grasp_label,
        "action_part": model.action_label,
        "model_vector": model.named_vector,
        "inertia": model.principal_inertia_kg_m2.tolist(),
        "mass_kg": model.mass_kg,
        "density_kg_m3": model.density_kg_m3,
        "mass_source": mass.source, "mass_guessed": mass.guessed,
        "center_of_mass": model.center_of_mass_m.tolist(),
        "x_offset_m": x_offset_m(model),
    }
    if as_json:
        click.echo(json.dumps(result))
        return
    click.echo(f"{model.name}: grasp part {model.grasp_label}, action part {model.action_label} "
               f"(positioned: grasp on +Z, action towards +X, base at the origin)")
    for part in parts:
        sq = part["superquadric"]
        role = {model.grasp_label: " grasp ", model.action_label: " action"}.get(part["label"], "       ")
        flag = "  POOR FIT" if part["poor_fit"] else ""
        click.echo(f"  part {part['label']:>2}{role} {part['points']:>6} pts  a=({sq['a1'] * 100:.2f}, "
                   f"{sq['a2'] * 100:.2f}, {sq['a3'] * 100:.2f}) cm  e=({sq['e1']:.2f}, {sq['e2']:.2f})  "
                   f"K=({sq['kx']:.2f}, {sq['ky']:.2f})  residual {part['residual_m'] * 1000:.2f} mm "
                   f"({part['relative_residual']:.1%}), inliers {part['inlier_fraction']:.0%}, "
                   f"coverage {part['coverage']:.0%}{flag}")
    click.echo("  model vector:")
    for name in VECTOR_NAMES:
        value = result["model_vector"][name]
        unit = "rad" if name.startswith("angle") else ("" if name[0] in "ek" else "m")
        click.echo(f"    {name:<14} {value:10.5f} {unit}")
    inertia = result["inertia"]
    click.echo(f"  mass {model.mass_kg:.4f} kg ({mass.source}; density {model.density_kg_m3:.0f} kg/m^3)")
    click.echo(f"  centre of mass ({', '.join(f'{c:.4f}' for c in result['center_of_mass'])}) m")
    click.echo(f"  principal inertia ({', '.join(f'{i:.3e}' for i in inertia)}) kg*m^2")


@cli.command(help=f"Write TOOL as a labelled binary PLY (x y z, nx ny nz, segm). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="PLY to write")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@click.option("--seed", default=0, show_default=True, help="sampling seed")
@_units_options
def export(tool: str, out: Path, points: int, seed: int, units: str, scale: float | None) -> None:
    from affordance_core.io import save_ply

    if out.suffix.lower() != ".ply":
        raise ToolInputError(out, "the export must be a .ply file")
    cloud = _load(tool, points, seed, units, scale).cloud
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
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@_units_options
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
    cloud = _load(tool, points, units=units, scale=scale).cloud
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


@cli.command(help=f"Simulate a person hammering a nail with TOOL in MuJoCo: ten randomised blows and their mode. "
                  f"Without --grasp-label and --action-label the tool is held by its most plausible (grasp, "
                  f"action) pair (--pairs N: the deepest of the N most plausible); an unlabelled file is "
                  f"segmented first. TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--grasp-label", type=int, help="label of the part held")
@click.option("--action-label", type=int, help="label of the part that strikes")
@click.option("--mass", "mass_kg", type=float, help="measured mass, kg (sets the density)")
@click.option("--material", help="material for the density (default: the built-in's own mass, else stainless_steel)")
@click.option("--trials", "n_trials", default=10, show_default=True, type=click.IntRange(1, 1000))
@click.option("--pairs", "n_pairs", default=1, show_default=True, type=click.IntRange(0, 132),
              help="without labels: 1 holds the tool by its most plausible (grasp, action) pair, as a person would; "
                   "N reports the deepest of the N most plausible (0: every ordered pair of the 4 largest parts; "
                   "a one-part tool is cut in two halves)")
@click.option("--resegment", is_flag=True, help="ignore the file's part labels and segment it")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@click.option("--frames", "frames_dir", type=click.Path(file_okay=False, path_type=Path),
              help="write PNG frames of the best pair's first trial here")
@click.option("--mjcf", "mjcf_path", type=click.Path(dir_okay=False, path_type=Path),
              help="write the best pair's MuJoCo world (MJCF) here")
@_units_options
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def simulate(tool: str, grasp_label: int | None, action_label: int | None, mass_kg: float | None,
             material: str | None, n_trials: int, n_pairs: int, resegment: bool, points: int,
             frames_dir: Path | None, mjcf_path: Path | None, units: str, scale: float | None,
             as_json: bool) -> None:
    import time

    from affordance_core import sim
    from affordance_core.assembly import tool_pairs
    from affordance_core.scoring import deepest, pair_choice, simulate_pairs, trial_seed

    started = time.perf_counter()
    if (grasp_label is None) != (action_label is None):
        raise click.UsageError("give both --grasp-label and --action-label, or neither")
    loaded = _load(tool, points, units=units, scale=scale)
    mass = _mass(loaded, mass_kg, material)
    pairs = tool_pairs(loaded, mass, grasp_label=grasp_label, action_label=action_label, resegment=resegment,
                       max_pairs=n_pairs or None)
    cloud = pairs.cloud
    simulated = simulate_pairs(pairs, n_trials)
    results = {key: (pairs.models[key], trial_seed(cloud.name, key), result)
               for key, result in simulated.items()}
    best = deepest(simulated)
    model, seed, result = results[best]
    if mjcf_path is not None:
        sim.save_mjcf(model, mjcf_path)
    frames = []
    if frames_dir is not None:
        from affordance_core.frames import render_trial_frames

        scene = sim.build_scene(model)
        _, frames = render_trial_frames(scene, sim.trial_setup(seed, 0, scene.params), frames_dir)
    summary = {
        "tool": cloud.name,
        "mode_m": result.mode_m,
        "category": result.category,
        "trials_m": list(result.depths_m),
        "trial_status": list(result.statuses),
        "grasp_part": best[0],
        "action_part": best[1],
        "pair_choice": pair_choice(len(results), labels_given=grasp_label is not None),
        "pairs": [{"grasp_part": g, "action_part": a, "mode_m": r.mode_m, "category": r.category}
                  for (g, a), (_, _, r) in results.items()],
        "mass_kg": model.mass_kg,
        "mass_source": mass.source, "mass_guessed": mass.guessed,
        "sim_version": sim.SIM_VERSION,
        "seconds": time.perf_counter() - started,
    }
    if frames:
        summary["frames"] = [str(f) for f in frames]
    if as_json:
        click.echo(json.dumps(summary))
        return
    click.echo(f"{cloud.name}: nail depth (mode of {n_trials} trials) {result.mode_m * 1000:.0f} mm, "
               f"category {result.category}; grasp part {best[0]}, action part {best[1]}, {summary['pair_choice']} "
               f"(mass {model.mass_kg:.3f} kg, {mass.source})")
    click.echo("  trials (mm): " + " ".join(f"{d * 1000:.1f}" if s == "ok" else s
                                           for d, s in zip(result.depths_m, result.statuses)))
    if len(results) > 1:
        click.echo("  pairs (grasp->action: mode mm): " + ", ".join(
            f"{g}->{a}: {r.mode_m * 1000:.0f}" for (g, a), (_, _, r) in results.items()))
    if frames:
        click.echo(f"  wrote {len(frames)} frames to {frames_dir}")
    if mjcf_path is not None:
        click.echo(f"  wrote {mjcf_path}")


def _check_base(base: str, grasp_label: int | None, action_label: int | None, points: int):
    """A built-in (whose parts hold any labels given), or a readable tool file (with both labels, or
    neither), which is returned loaded (``assembly.LoadedTool``; None for a built-in)."""
    from affordance_core.tools import BUILTIN_TOOLS

    builtin = BUILTIN_TOOLS.get(base.lower())
    if builtin is not None:
        require_parts(base, {p.label for p in builtin.parts}, grasp_label, action_label)
        return None
    # A missing or unreadable file says so first. The variant flows read files in metres.
    named = base.replace("{", "{{").replace("}", "}}")  # the advice is a format string
    loaded = _load(base, points, how=f"convert it to metres first (affordance export {named} {{fix}} --out COPY.ply)")
    if (grasp_label is None) != (action_label is None):
        raise click.UsageError("a tool file needs both --grasp-label and --action-label, or neither")
    if grasp_label is not None:  # else segmented if unlabelled, and held by its most plausible pair
        labels = set() if loaded.cloud.labels is None else {int(label) for label in loaded.cloud.part_labels}
        require_parts(base, labels, grasp_label, action_label)
    return loaded


def _base_model(base: str, grasp_label: int | None, action_label: int | None, points: int,
                material: str | None = None):
    """A variant design's positioned base tool: a built-in with its own parts and mass, or a tool file,
    loaded once."""
    from affordance_core.assembly import base_model

    loaded = _check_base(base, grasp_label, action_label, points)
    return base_model(base if loaded is None else loaded, grasp_label=grasp_label, action_label=action_label,
                      material=material, n_points=points)


def _design_options(command):
    """The variant design options shared by ``variants`` and ``generate``."""
    options = [
        click.option("--method", type=click.Choice(["sweep", "sobol"]), default="sweep", show_default=True),
        click.option("--n", "n", default=256, show_default=True, type=click.IntRange(1, 1 << 20),
                     help="Sobol designs: variants per base (rounded up to a power of two)"),
        click.option("--steps", default=18, show_default=True, type=click.IntRange(1, 100),
                     help="sweeps: steps each way per entry"),
        click.option("--seed", default=0, show_default=True, help="Sobol scrambling seed"),
    ]
    for option in reversed(options):
        command = option(command)
    return command


@cli.command(help="Write tool variants' model vectors to a Parquet table: a one-at-a-time sweep of BASE's "
                  "vector (thesis 4.4) or a Sobol design over the bounds learnt from the ToolWeb tools. "
                  f"BASE is {TOOL_HELP}; a file must carry part labels.")
@click.argument("base")
@_design_options
@click.option("--grasp-label", type=int, help="label of the part held (files)")
@click.option("--action-label", type=int, help="label of the part that strikes (files)")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help=".parquet table to write")
def variants(base: str, method: str, n: int, steps: int, seed: int, grasp_label: int | None,
             action_label: int | None, out: Path) -> None:
    from affordance_core import variants as variant_design
    from storage.variants import write_variants

    if out.suffix.lower() != ".parquet":
        raise ToolInputError(out, "a variant table must be a .parquet file")
    model = _base_model(base, grasp_label, action_label, points=30_000)
    cloud = model.cloud
    if method == "sweep":
        designed = variant_design.sweep(model, cloud.name, steps=steps)
    else:
        designed = variant_design.sobol(variant_design.shipped_bounds(), n, seed, cloud.name, base=model)
    write_variants(designed, out)
    click.echo(f"wrote {out}: {len(designed)} {method} variants of {cloud.name}")


@cli.command(help="Simulate every variant of each --base tool (a sweep or a Sobol design, ten trials each) "
                  "through the Prefect flow generate_dataset and store the results in a Parquet dataset. "
                  "With no Prefect server configured it runs in Prefect's ephemeral mode. "
                  f"A base is {TOOL_HELP}; a file without --grasp-label and --action-label is segmented if "
                  "unlabelled and held by its most plausible part pair.")
@click.option("--base", "bases", multiple=True, required=True, help="a base tool (repeatable)")
@_design_options
@click.option("--dataset", default="default", show_default=True, help="dataset name")
@click.option("--store", type=click.Path(file_okay=False, path_type=Path),
              help="store root (default: $AFFORDANCE_HOME, else ~/.affordance)")
@click.option("--runner", type=click.Choice(["threads", "dask"]), default="threads", show_default=True,
              help="threads: one per core; dask: a local cluster, or --dask-address")
@click.option("--dask-address", help="a Dask scheduler, e.g. tcp://scheduler.example.org:8786 (with --runner dask)")
@click.option("--workers", type=click.IntRange(1, 1024), help="threads or local Dask workers (default: the cores)")
@click.option("--grasp-label", type=int, help="label of the part held (files)")
@click.option("--action-label", type=int, help="label of the part that strikes (files)")
@click.option("--material", help="density of file bases (default: stainless_steel)")
@click.option("--masses", "masses_csv", type=click.Path(dir_okay=False, path_type=Path),
              help="CSV of file,mass_kg[,...] (ToolWeb's ground-truth CSVs as they are): measured masses of file bases")
@click.option("--points", default=8000, show_default=True, type=click.IntRange(500, 1_000_000),
              help="cloud samples of each base tool")
@click.option("--batch-rows", default=32, show_default=True, type=click.IntRange(1, 100_000),
              help="rows per batch file written as results arrive")
@click.option("--json", "as_json", is_flag=True, help="print the summary as one JSON object")
def generate(bases: tuple[str, ...], method: str, n: int, steps: int, seed: int, dataset: str, store: Path | None,
             runner: str, dask_address: str | None, workers: int | None, grasp_label: int | None,
             action_label: int | None, material: str | None, masses_csv: Path | None, points: int, batch_rows: int,
             as_json: bool) -> None:
    from affordance_core.evaluation import read_masses
    from storage.dataset import dataset_path, read_dataset

    if dask_address and runner != "dask":
        raise click.UsageError("--dask-address needs --runner dask")
    dataset_path(dataset, store)
    masses = read_masses(masses_csv) if masses_csv is not None else None
    for base in bases:  # a bad base fails before Prefect starts
        _check_base(base, grasp_label, action_label, points)
    read_dataset(dataset, store, include_failed=True)  # so does a corrupt or foreign file in the dataset
    from flows.generate import generate_dataset
    summary = _run_flow(generate_dataset, list(bases), method=method, n=n, steps=steps, seed=seed, dataset=dataset,
                        store=None if store is None else str(store), runner=runner, dask_address=dask_address,
                        workers=workers, grasp_label=grasp_label, action_label=action_label, material=material,
                        n_points=points, batch_rows=batch_rows, masses=masses)
    if as_json:
        click.echo(json.dumps(summary.as_dict()))
    else:
        click.echo(f"dataset {summary.dataset} at {summary.path}: {summary.designed} variants designed, "
                   f"{summary.stored} already stored, {summary.done} done ({summary.cached} from cache), "
                   f"{summary.failed} failed; {summary.trials_per_s:.0f} trials/s, {summary.seconds:.1f} s")
    if summary.failed:
        raise _Failed(f"{summary.failed} of {summary.designed} variants failed after their retries; their rows, "
                      f"with the error, are kept in {summary.failed_path} (affordance dataset info {dataset} "
                      f"--failed lists them); a rerun tries them again")
    if not summary.done + summary.stored:
        raise _Failed(f"dataset {dataset}: nothing was produced ({summary.designed} variants designed)")


@cli.group()
def dataset() -> None:
    """Inspect stored datasets."""


@dataset.command("info")
@click.argument("name")
@click.option("--store", type=click.Path(file_okay=False, path_type=Path),
              help="store root (default: $AFFORDANCE_HOME, else ~/.affordance)")
@click.option("--failed", "list_failed", is_flag=True, help="also list the failed variants and their errors")
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def dataset_info(name: str, store: Path | None, list_failed: bool, as_json: bool) -> None:
    """Row counts per base tool, the schema and the category histogram of dataset NAME."""
    import pyarrow.compute as pc

    from storage.dataset import DATASET_SCHEMA, dataset_info as read_info, read_dataset

    info = read_info(name, store)
    payload = {"dataset": name, "path": str(info.path), "files": info.files, "rows": sum(info.rows_by_base.values()),
               "rows_by_base": info.rows_by_base, "failed_by_base": info.failed_by_base,
               "failed_path": str(info.failed_path), "categories": {str(k): v for k, v in info.categories.items()},
               "schema": {f.name: str(f.type) for f in DATASET_SCHEMA}}
    if list_failed:
        table = read_dataset(name, store, include_failed=True)
        table = table.filter(pc.is_valid(table.column("error")))
        payload["failed"] = [{k: r[k] for k in ("variant_id", "base", "parameter", "error")}
                             for r in table.select(["variant_id", "base", "parameter", "error"]).to_pylist()]
    if as_json:
        click.echo(json.dumps(payload))
        return
    click.echo(f"dataset {name} at {info.path}: {payload['rows']} variants in {info.files} files")
    for base in sorted(set(info.rows_by_base) | set(info.failed_by_base)):
        click.echo(f"  {base}: {info.rows_by_base.get(base, 0)} rows, {info.failed_by_base.get(base, 0)} failed")
    if info.failed_by_base:
        click.echo(f"failed variants (rows with their error) are kept in {info.failed_path}")
    for r in payload.get("failed", []):
        click.echo(f"  {r['variant_id']} {r['base']} {r['parameter'] or '-'}: {r['error']}")
    from affordance_core.categories import CATEGORY_NAMES

    click.echo("categories:")
    for category in (1, 2, 3, 4):
        count = info.categories.get(category, 0)
        click.echo(f"  {category} {CATEGORY_NAMES[category]:<19} {count:5d} {'#' * round(40 * count / max(1, payload['rows']))}")
    click.echo("schema:")
    for field in DATASET_SCHEMA:
        click.echo(f"  {field.name}: {field.type}{'' if field.nullable else ' (required)'}")


@cli.command("tools")
def list_tools() -> None:
    """List the built-in tools."""
    from affordance_core.tools import BUILTIN_TOOLS

    for name, tool in BUILTIN_TOOLS.items():
        parts = ", ".join(f"{p.label} {p.name}" for p in tool.parts)
        click.echo(f"{name:<10} {tool.mass_kg:6.3f} kg  parts: {parts}  - {tool.description}")



@cli.command(help="Train predictors on a stored dataset (Prefect flow train_predictors) into the model registry. "
                  "Default: the thesis' HO, HP+I and HP-I on the default dataset. MB+IM, ours, learns from every "
                  "base tool of its dataset; --folds K also trains K ensembles that each leave a K-th of the tool "
                  "families (ToolWeb classes and their near-synonyms) out, which `evaluate` uses to judge each tool "
                  "by nets that never saw a ToolWeb tool of its family (the built-in tools stay in every fold).")
@click.option("--dataset", default="default", show_default=True, help="dataset to learn from")
@click.option("--predictor", "predictors", multiple=True,
              help="HO, HP+I, HP-I or MB+IM (repeatable; default: HO, HP+I, HP-I)")
@click.option("--members", default=10, show_default=True, type=click.IntRange(1, 100), help="nets per ensemble")
@click.option("--folds", default=0, show_default=True, type=click.IntRange(0, 50),
              help="class folds for MB+IM's honest evaluation (0: none)")
@_STORE_OPTION
@click.option("--json", "as_json", is_flag=True, help="print the summaries as one JSON object")
def train(dataset: str, predictors: tuple[str, ...], members: int, folds: int, store: Path | None,
          as_json: bool) -> None:
    from affordance_core.learning import PREDICTOR_SPECS
    from storage.dataset import dataset_path

    unknown = [p for p in predictors if p not in PREDICTOR_SPECS]
    if unknown:
        raise click.UsageError(f"unknown predictor {unknown[0]!r} (known: {', '.join(PREDICTOR_SPECS)})")
    if not dataset_path(dataset, store).is_dir():
        raise ToolInputError(dataset_path(dataset, store), "no such dataset; build it with 'affordance generate'")
    from flows.train import train_predictors

    summaries = _run_flow(train_predictors, dataset, list(predictors) or None, None if store is None else str(store),
                          members, folds)
    if as_json:
        click.echo(json.dumps({"dataset": dataset, "predictors": summaries}))
        return
    for s in summaries:
        click.echo(f"{s['predictor']}: {s['members']} nets on {s['rows']} rows; test RMSE {1e3 * s['rmse_m']:.2f} mm, "
                   f"R^2 {s['r2']:.3f}, category exact {100 * s['category_exact']:.0f}% -> {s['path']}")


@cli.command(help="List the predictors in the registry (stored, newest first) and those shipped in the package.")
@_STORE_OPTION
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def predictors(store: Path | None, as_json: bool) -> None:
    from storage.registry import list_predictors

    entries = list_predictors(store)
    if as_json:
        click.echo(json.dumps({"predictors": [
            {"name": e.name, "model_id": e.model_id, "path": str(e.path), "created_at": e.created_at,
             "shipped": e.shipped, "dataset": e.dataset, "test": e.test_metrics} for e in entries]}))
        return
    for e in entries:
        rmse = e.test_metrics.get("rmse_m")
        click.echo(f"{e.name:<14} {'shipped' if e.shipped else 'stored':<7} {e.model_id} {e.created_at:<25} "
                   f"dataset {e.dataset}, test RMSE {'-' if rmse is None else f'{1e3 * rmse:.2f} mm'}")


@cli.command(help=f"Predict how well TOOL hammers a nail: segment it if unlabelled, hold it by its most "
                  f"plausible (grasp, action) pair (--pairs N: each predictor's deepest of N). TOOL is {TOOL_HELP}.")
@click.argument("tool")
@click.option("--mass", "mass_kg", type=float, help="measured mass, kg (sets the density)")
@click.option("--material", help="material for the density (default: the built-in's own mass, else stainless_steel)")
@click.option("--predictor", "names", multiple=True, help="predictor name (repeatable; default: every shipped one)")
@click.option("--grasp-label", type=int, help="label of the part held (with --action-label: only that pair)")
@click.option("--action-label", type=int, help="label of the part that strikes")
@click.option("--pairs", "n_pairs", default=1, show_default=True, type=click.IntRange(0, 132),
              help="without labels: 1 holds the tool by its most plausible pair; N keeps each predictor's deepest "
                   "of the N most plausible (0: every ordered pair of the 4 largest parts)")
@click.option("--resegment", is_flag=True, help="ignore the file's part labels and segment it")
@click.option("--points", default=30_000, show_default=True, help="samples for built-ins and mesh files")
@_STORE_OPTION
@_units_options
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def score(tool: str, mass_kg: float | None, material: str | None, names: tuple[str, ...], grasp_label: int | None,
          action_label: int | None, n_pairs: int, resegment: bool, points: int, store: Path | None,
          units: str, scale: float | None, as_json: bool) -> None:
    import time

    from affordance_core.assembly import tool_pairs
    from affordance_core.scoring import best_pair, pair_choice, predict_pairs, primary_predictor
    from storage.registry import load_predictor, shipped_names

    started = time.perf_counter()
    if (grasp_label is None) != (action_label is None):
        raise click.UsageError("give both --grasp-label and --action-label, or neither")
    tool_loaded = _load(tool, points, units=units, scale=scale)
    cloud = tool_loaded.cloud
    mass = _mass(tool_loaded, mass_kg, material)
    loaded = [load_predictor(n, store) for n in (names or shipped_names())]
    pairs = tool_pairs(tool_loaded, mass, grasp_label=grasp_label, action_label=action_label, resegment=resegment,
                       max_pairs=n_pairs or None)
    predictions = predict_pairs(pairs, loaded)
    primary = primary_predictor([p.name for p in loaded])
    chosen = best_pair(predictions, primary)
    result = {"tool": cloud.name, "grasp_part": chosen[0], "action_part": chosen[1],
              "mass_kg": pairs.models[chosen].mass_kg, "mass_source": mass.source, "mass_guessed": mass.guessed,
              "segmented": pairs.segmented,
              "pairs_tried": len(pairs.models),
              "pair_choice": pair_choice(len(pairs.models), labels_given=grasp_label is not None),
              "predictions": {}}
    for p in loaded:
        pair = best_pair(predictions, p.name)
        result["predictions"][p.name] = {**predictions[pair][p.name].as_dict(), "grasp_part": pair[0],
                                         "action_part": pair[1]}
    result["seconds"] = time.perf_counter() - started
    if as_json:
        click.echo(json.dumps(result))
        return
    from affordance_core.categories import CATEGORY_NAMES

    best_for = f", best for {primary}" if len(pairs.models) > 1 else ""
    click.echo(f"{cloud.name}: grasp part {chosen[0]}, action part {chosen[1]} ({result['pair_choice']}{best_for}; "
               f"mass {result['mass_kg']:.3f} kg, {mass.source}"
               f"{'; segmented automatically' if pairs.segmented else ''})")
    for name, p in result["predictions"].items():
        click.echo(f"  {name:<6} {1e3 * p['depth_m']:6.1f} mm +- {1e3 * p['std_m']:.1f}  category {p['category']} "
                   f"({CATEGORY_NAMES[p['category']]}), pair {p['grasp_part']}->{p['action_part']}")
    click.echo(f"  {result['seconds']:.2f} s")


@cli.command(help="Judge every tool of a labels CSV (file,mass_kg,rating; ToolWeb's CSVs as they are) with each "
                  "predictor, the simulator and two baselines; write report.json, report.md and PNG charts "
                  "(Prefect flow evaluate_predictors).")
@click.option("--tools", "tools_dir", required=True, type=click.Path(path_type=Path), help="folder of tool files")
@click.option("--labels", "labels_csv", required=True, type=click.Path(path_type=Path), help="file,mass_kg,rating CSV")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="folder for the report")
@click.option("--predictor", "names", multiple=True, help="predictor name (repeatable; default: every shipped one)")
@click.option("--trials", "n_trials", default=10, show_default=True, type=click.IntRange(1, 1000))
@click.option("--pairs", "n_pairs", default=1, show_default=True, type=click.IntRange(1, 132),
              help="1: each tool held by its most plausible pair; N: each judge's deepest of the N most plausible")
@click.option("--limit", type=click.IntRange(1, 100_000), help="only the first N tools (a quick look)")
@_STORE_OPTION
def evaluate(tools_dir: Path, labels_csv: Path, out_dir: Path, names: tuple[str, ...], n_trials: int,
             n_pairs: int, limit: int | None, store: Path | None) -> None:
    from affordance_core.evaluation import read_labels
    from storage.registry import load_predictor

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the flow warns about left-out rows itself
        read_labels(labels_csv, tools_dir)  # bad labels fail before Prefect starts
    for name in names:
        load_predictor(name, store)
    from flows.evaluate import evaluate_predictors

    report = _run_flow(evaluate_predictors, str(tools_dir), str(labels_csv), str(out_dir), list(names) or None,
                       None if store is None else str(store), n_trials, limit, n_pairs)
    click.echo(f"{len(report['tools'])} tools judged ({len(report['errors'])} could not be) -> {out_dir}/report.md")
    click.echo(f"{'judge':<10} {'mean|diff|':>10} {'exact':>6} {'within1':>8} {'spearman':>9} {'vs sim':>7}")
    for name in report["judges"]:
        s = report["summary"][name]
        vs = s.get("vs_simulator", {}).get("mean_abs_category_diff", float("nan"))
        click.echo(f"{name:<10} {s['mean_abs_category_diff']:>10.2f} {100 * s['exact']:>5.0f}% "
                   f"{100 * s['within_one']:>7.0f}% {s['spearman_depth_rating']:>9.2f} {vs:>7.2f}")
    if report["errors"]:
        raise _Failed(f"{len(report['errors'])} of {len(report['errors']) + len(report['tools'])} tools could not "
                      f"be judged (listed under 'errors' in {out_dir}/report.json), e.g. {report['errors'][0]}")


def main() -> None:
    cli()


if __name__ == "__main__":
    main()

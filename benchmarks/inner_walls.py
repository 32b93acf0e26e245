"""Which parts of a scan mesh show an inner wall: the shapes behind ``shells.INNER_WALL_SHARE``.

Every ToolWeb tool rated for scooping is scanned as a scanner's software
writes it (``sl_2v_mesh`` of ``benchmarks/scans.py``, seeded by the tool's
name), its labels dropped, segmented anew and held by its scooping pair, as
``benchmarks/task_scans.py`` does. For each part whose surface cells are bare
enough to open it (``shells.OPEN_SHARE``) it reports the share of its points
whose face normals point into its superquadric (``shells.inner_wall_share``)
and whether it opens now. The ToolWeb clouds that carry normals of their own
are judged as though those were a mesh's faces', to show what trusting a
point cloud's normals would change. No rating is read but the family.

    PYTHONPATH=. python benchmarks/inner_walls.py --out /tmp/inner_walls.json
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from affordance_core import shells  # noqa: E402
from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.evaluation import read_labels, tool_family  # noqa: E402
from affordance_core.io import atomic_path, load_tool  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.task import get_task  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scans import scan_copy  # noqa: E402  (benchmarks/scans.py)

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
TASK = "scooping_grains"


def parts_of(model) -> list[dict]:
    """Each part the scooping scene builds (``shells.part_openings``, the action part joined): bare share,
    inner-wall share, open by its cells alone and open now."""
    as_mesh = replace(model, cloud=model.cloud.replace(normals_from_faces=True))  # ToolWeb's own normals too
    judged = shells.part_openings(as_mesh, shells.N_ETA, shells.N_OMEGA, model.joined)
    return [{"label": int(label), "action": bool(label == model.action_label), "bare": float(np.mean(~covered)),
             "inner_wall": share, "open_by_cells": shells.is_open(covered), "open": shells.is_open(covered, share)}
            for label, (sq, covered, share) in judged.items()]


def survey(job: tuple) -> dict:
    path, mass_kg, kind = job
    name = path.name.removesuffix("_3dwh.ply")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cloud = load_tool(path)
        if kind == "sl_2v_mesh":
            cloud = scan_copy(cloud, kind, name).replace(labels=None)
        try:
            pairs = tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), max_pairs=1, task=TASK)
        except ValueError as err:
            return {"tool": name, "kind": kind, "error": str(err)}
    return {"tool": name, "family": tool_family(path.name), "kind": kind, "parts": parts_of(pairs.first_model)}


def by_family(rows: list[dict]) -> dict:
    """Per family: parts open by their cells, those still open, and the inner-wall shares of each."""
    out = {}
    for row in rows:
        f = out.setdefault(row["family"], {"tools": 0, "open_by_cells": 0, "open": 0, "kept": [], "closed": []})
        f["tools"] += 1
        for part in row["parts"]:
            if part["open_by_cells"]:
                f["open_by_cells"] += 1
                f["open"] += part["open"]
                f["kept" if part["open"] else "closed"].append(round(part["inner_wall"], 3))
    return out


def markdown(payload: dict) -> str:
    lines = ["# Inner walls on scan meshes", "", f"Command: `{payload['command']}` ({payload['date']}, "
             f"{payload['wall_s'] / 60:.1f} minutes). A part opens where {shells.OPEN_SHARE:.0%} of its cells are "
             f"bare and, on a mesh, {shells.INNER_WALL_SHARE:.0%} of its points face into it.", ""]
    for kind, title in (("sl_2v_mesh", "sl_2v_mesh copies"), ("clean", "ToolWeb's clouds with normals of their "
                                                                         "own, judged as though a mesh's")):
        lines += [f"## {title}", "", "| family | tools | parts open by cells | still open | inner-wall shares of "
                  "those that close | of those that stay open |", "|---|---:|---:|---:|---|---|"]
        for family, f in sorted(payload["families"][kind].items()):
            def span(values):
                return f"{min(values):.2f}-{max(values):.2f}" if values else ""
            lines.append(f"| {family} | {f['tools']} | {f['open_by_cells']} | {f['open']} | {span(f['closed'])} | "
                         f"{span(f['kept'])} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    ratings = args.toolweb / get_task(TASK).ratings_csv
    if not ratings.is_file():
        print(f"error: {ratings}: no such file (--toolweb: ToolWeb's folder with its ratings)", file=sys.stderr)
        sys.exit(2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the CSV's unmatched rows and the files' re-estimated normals
        tools = read_labels(ratings, args.toolweb)[0]
        jobs = [(t.path, t.mass_kg, "sl_2v_mesh") for t in tools]
        jobs += [(t.path, t.mass_kg, "clean") for t in tools if load_tool(t.path).normals is not None]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        rows = pool.map(survey, jobs, chunksize=1)
    failed = [r for r in rows if "error" in r]
    rows = [r for r in rows if "error" not in r]
    payload = {"command": f"PYTHONPATH=. python benchmarks/inner_walls.py --out {args.out}",
               "date": time.strftime("%Y-%m-%d"), "wall_s": time.perf_counter() - started,
               "open_share": shells.OPEN_SHARE, "inner_wall_share": shells.INNER_WALL_SHARE,
               "facing_in_cos": shells.FACING_IN_COS,
               "families": {kind: by_family([r for r in rows if r["kind"] == kind])
                            for kind in ("sl_2v_mesh", "clean")},
               "per_tool": rows, "failed": failed}
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(payload, indent=1) + "\n")
    with atomic_path(args.out.with_suffix(".md")) as tmp:
        tmp.write_text(markdown(payload))
    print(markdown(payload))
    if failed:
        sys.exit(f"{len(failed)} tools not surveyed: " + "; ".join(f"{r['tool']} ({r['error']})" for r in failed))


if __name__ == "__main__":
    main()

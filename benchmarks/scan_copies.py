"""Write scan-like copies of ToolWeb's rated tools as unlabelled tool files, for training on scans.

Each rated ToolWeb cloud is scanned under the given presets of
``benchmarks/scans.py``, with seeds of its own (the CRC-32 of the name and
``/train``: not the copies ``scans.py`` judges), and written without labels,
so ``affordance generate`` segments it as it would a robot's scan. A copy of
``hammer_3_3dwh.ply`` under the k-th preset is ``hammer_<1000k+3>_3dwh.ply``:
its class and family stay the source's, so family folds hold it out with
its source. ``masses.csv`` beside them gives each copy its source's
measured mass.

    PYTHONPATH=. python benchmarks/scan_copies.py /tmp/scan_bases --presets tof_2v,sl_1v
    affordance generate --dataset broad --method sobol --n 16 --masses /tmp/scan_bases/masses.csv \\
        --base /tmp/scan_bases/*.ply
"""

from __future__ import annotations

import argparse
import warnings
import zlib
from pathlib import Path

from affordance_core.evaluation import read_labels
from affordance_core.io import load_tool, save_ply
from affordance_core.scanners import ScanSpec
from affordance_core.scans import save_scan_mesh, scan
from benchmarks.scans import DISTANCE_M, MESH_PRESETS, PRESETS, TOOLWEB


def copy_name(source: Path, preset_index: int) -> str:
    """``hammer_3_3dwh.ply`` under the k-th preset (from 1) -> ``hammer_<1000k+3>_3dwh.ply``."""
    stem = source.name.removesuffix("_3dwh.ply")
    family, number = stem.rsplit("_", 1)
    return f"{family}_{1000 * preset_index + int(number)}_3dwh.ply"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="folder for the copies and masses.csv")
    parser.add_argument("--data", type=Path, default=TOOLWEB, help="ToolWeb folder")
    parser.add_argument("--presets", default="tof_2v,sl_1v", help="comma-separated presets of benchmarks/scans.py")
    args = parser.parse_args()
    presets = [p for p in args.presets.split(",") if p]
    unknown = [p for p in presets if PRESETS.get(p) is None]
    if unknown:
        parser.error(f"not scan presets: {', '.join(unknown)} (known: {', '.join(p for p in PRESETS if PRESETS[p])})")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the CSV's misnamed rows and re-estimated normals
        tools, _ = read_labels(args.data / "groundtruth_hammering_nail.csv", args.data)
    args.out.mkdir(parents=True, exist_ok=True)
    masses = []
    for tool in sorted(tools, key=lambda t: t.path.name):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            clean = load_tool(tool.path)
        for k, preset in enumerate(presets, start=1):
            name = copy_name(tool.path, k)
            spec = ScanSpec(distance_m=DISTANCE_M, seed=zlib.crc32(f"{tool.path.name}/train".encode()),
                            **PRESETS[preset])
            if preset in MESH_PRESETS:  # the range images' mesh itself, as a scanner writes it
                save_scan_mesh(clean.replace(labels=None, name=Path(name).stem), spec, args.out / name)
            else:
                save_ply(scan(clean, spec).replace(labels=None, name=Path(name).stem), args.out / name)
            masses.append(f"{name},{tool.mass_kg}")
        print(f"{tool.path.name}: {len(presets)} copies", flush=True)
    (args.out / "masses.csv").write_text("\n".join(masses) + "\n")
    print(f"{len(masses)} copies of {len(tools)} rated tools in {args.out}")


if __name__ == "__main__":
    main()

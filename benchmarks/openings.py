"""How well variants keep their base's openings: for open ToolWeb tools, the cells of the action part's
(``shells.N_ETA`` x ``N_OMEGA``) grid that a variant's scene would judge otherwise than its base's.

Each base is held by its most plausible pair; its variants are ``design_variants`` (``--method``, ``--n``,
seed 0). A variant counts as closed when the scene finds its action part closed (``ToolModel.action_openings``
is None), else by the number of cells that differ from the base's mask. Writes OUT (JSON) and prints a table.

    PYTHONPATH=. .venv/bin/python benchmarks/openings.py --out benchmarks/openings.json
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
TOOLWEB = Path(__file__).resolve().parents[2] / "shared" / "data" / "toolweb"

from affordance_core import assembly, shells  # noqa: E402
from affordance_core.io import atomic_path  # noqa: E402
from affordance_core.alteration import apply_vector  # noqa: E402
from affordance_core.variants import design_variants  # noqa: E402

TOOLS = ("mug_1", "mug_2", "spoon_2", "tablespoon_1", "bowl_2", "ladle_1")
"""Open tools of four families: mugs, spoons, a bowl, the ladle."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--toolweb", type=Path, default=TOOLWEB)
    parser.add_argument("--method", choices=["sobol", "local"], default="local")
    parser.add_argument("--n", type=int, default=8, help="variants of each tool")
    args = parser.parse_args()
    rows = []
    for name in TOOLS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # re-estimated normals: the data's own
            base = assembly.base_model(str(args.toolweb / f"{name}_3dwh.ply"))
        own = base.action_openings
        if own is None:
            rows.append({"tool": name, "open": False})
            continue
        changed = []
        for variant in design_variants(base, name, args.method, n=args.n, seed=0)[1:]:
            mask = apply_vector(base, variant.vector).action_openings
            changed.append(None if mask is None else int((mask != own).sum()))
        rows.append({"tool": name, "open": True, "bare_cells": int((~own).sum()), "changed_cells": changed})
        shown = " ".join("closed" if c is None else str(c) for c in changed)
        print(f"{name:14s} bare {int((~own).sum()):3d} of {own.size}: {shown}", flush=True)
    payload = {"command": " ".join(["benchmarks/openings.py", *sys.argv[1:]]), "date": date.today().isoformat(),
               "method": args.method, "n": args.n, "grid": [shells.N_ETA, shells.N_OMEGA], "tools": rows}
    with atomic_path(args.out) as tmp:
        Path(tmp).write_text(json.dumps(payload, indent=1) + "\n")


if __name__ == "__main__":
    main()

"""Learn the Sobol variant bounds from the ToolWeb tools' fitted model vectors.

Every labelled ToolWeb cloud is fitted part by part; every ordered (grasp,
action) pair of its four largest parts gives one 10-vector; the bounds are
their range padded by 10% (``variants.bounds_from_vectors``). They ship as
``affordance_core/data/vector_bounds.json`` so that ``affordance variants
--method sobol`` works with no external data.

    PYTHONPATH=. .venv/bin/python scripts/learn_vector_bounds.py
"""

from __future__ import annotations

import itertools
import json
import warnings
from pathlib import Path

from affordance_core.errors import ToolInputError
from affordance_core.io import atomic_path, load_tool
from affordance_core.model import VECTOR_NAMES, build_tool_model, fit_parts
from affordance_core.variants import bounds_from_vectors

REPO = Path(__file__).resolve().parents[1]
TOOLWEB = REPO.parent / "shared" / "data" / "toolweb"
OUT = REPO / "affordance_core" / "data" / "vector_bounds.json"


def main() -> None:
    vectors, tools = [], 0
    for path in sorted(TOOLWEB.glob("*_3dwh.ply")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cloud = load_tool(path)
        if cloud.labels is None or len(cloud.part_labels) < 2:
            continue
        try:
            parts, fits = fit_parts(cloud)
        except ToolInputError:
            continue
        tools += 1
        largest = sorted(fits, key=lambda label: (-fits[label].n_points, label))[:4]
        for grasp, action in itertools.permutations(sorted(largest), 2):
            vectors.append(build_tool_model(cloud, parts, grasp, action, density_kg_m3=1000.0).vector)
    bounds = bounds_from_vectors(vectors, margin=0.1)
    payload = {
        "names": list(VECTOR_NAMES),
        "low": [float(v) for v in bounds.low],
        "high": [float(v) for v in bounds.high],
        "source": f"{len(vectors)} (grasp, action) pairs of {tools} labelled ToolWeb tools, 10% margin",
        "command": "PYTHONPATH=. .venv/bin/python scripts/learn_vector_bounds.py",
    }
    with atomic_path(OUT) as tmp:
        tmp.write_text(json.dumps(payload, indent=1) + "\n")
    for name, lo, hi in zip(VECTOR_NAMES, bounds.low, bounds.high):
        print(f"{name:<14} {lo:10.4f} {hi:10.4f}")
    print(payload["source"])


if __name__ == "__main__":
    main()

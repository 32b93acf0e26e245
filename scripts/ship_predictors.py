"""Copy the newest stored predictors into the package as its shipped defaults.

    python scripts/ship_predictors.py [--store DIR] [NAME ...]

Run after ``affordance train`` (the thesis' three, from the default dataset)
and ``affordance train --dataset broad --predictor MB+IM`` (README). The
shipped files are what ``affordance score`` uses before any training, and
tests/flows/test_train.py checks a retrain from the default dataset agrees
with them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from affordance_core.learning import PREDICTOR_SPECS  # noqa: E402
from storage.registry import load_predictor, ship_predictor  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(PREDICTOR_SPECS), help="predictors to ship")
    parser.add_argument("--store", help="store root (default: $AFFORDANCE_HOME, else ~/.affordance)")
    args = parser.parse_args()
    for name in args.names:
        predictor = load_predictor(name, args.store, shipped=False)
        path = ship_predictor(predictor)
        print(f"shipped {name} (dataset {predictor.meta.get('dataset')}, {predictor.meta.get('rows')} rows, "
              f"created {predictor.meta.get('created_at')}) -> {path}")


if __name__ == "__main__":
    main()

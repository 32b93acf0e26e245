"""Copy the newest stored predictors into the package as its shipped defaults, and the datasets named.

    python scripts/ship_predictors.py [--store DIR] [--dataset NAME ...] [NAME ...]

Run after ``affordance train`` (the thesis' three, from the default dataset)
and ``affordance train --dataset broad --predictor MB+IM`` (README), with
``--dataset default``. The shipped files are what ``affordance score`` uses
before any training. tests/flows/test_train.py checks that a retrain from
the shipped default dataset agrees with the shipped predictors, and that a
sample of its variants, simulated again, gives its rows.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from affordance_core.learning import PREDICTOR_SPECS  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from storage.dataset import ship_dataset  # noqa: E402
from storage.registry import load_predictor, ship_predictor  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(PREDICTOR_SPECS), help="predictors to ship")
    parser.add_argument("--store", help="store root (default: $AFFORDANCE_HOME, else ~/.affordance)")
    parser.add_argument("--dataset", dest="datasets", action="append", default=[],
                        help="also ship this dataset's rows (repeatable; the thesis' three learn from 'default')")
    args = parser.parse_args()
    for name in args.datasets:
        path = ship_dataset(name, args.store)
        print(f"shipped dataset {name} ({pq.read_metadata(path).num_rows} rows) -> {path}")
    for name in args.names:
        predictor = load_predictor(name, args.store, shipped=False)
        path = ship_predictor(predictor)
        print(f"shipped {name} (dataset {predictor.meta.get('dataset')}, {predictor.meta.get('rows')} rows, "
              f"created {predictor.meta.get('created_at')}) -> {path}")


if __name__ == "__main__":
    main()

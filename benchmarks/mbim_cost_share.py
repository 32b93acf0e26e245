"""How much of MB+IM's learnt cost to take, chosen by family folds against the simulator.

Hammering's MB+IM predicts the ideal blow's log depth (stopped where the tool
meets the box) less what its nets learnt a shape costs that blow: per
member a log-depth difference of at most 0 (``offset_bounds``). This takes
a share of that cost, from 0 (the stopped ideal blow alone) to 1 (the nets'
whole cost, whatever share ``train --folds`` chose), on saved
``benchmarks/scans.py --simulate --out`` runs, which keep each copy's features
at its pair: every copy judged by the fold ensemble that never saw its family
(the output counts them), against the simulator's category at that pair, and
the files' own labels too where the run simulated them. For each family
in turn the share agreeing most often on the other families (every kind of
copy pooled; among equals the larger) is chosen and the family judged with
it. Nothing is simulated or trained: seconds.

    PYTHONPATH=. python benchmarks/mbim_cost_share.py --store DIR RUN.json [RUN.json ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import NoReturn

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from affordance_core.evaluation import tool_class, tool_family  # noqa: E402
from affordance_core.judging import choose_predictor  # noqa: E402
from affordance_core.learning import COST_SHARES, OURS  # noqa: E402
from affordance_core.predictor import Predictor  # noqa: E402
from affordance_core.task import task_spec  # noqa: E402

OWN = "own labels"


def fail(message: str) -> NoReturn:
    """Bad input: one line on stderr, exit status 2."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def copies(paths: list[Path]) -> list[dict]:
    """Every rated, simulated copy in the runs (and each file's own labels once): its kind, tool, family,
    features and the simulator's category."""
    out, seen = [], set()
    for path in paths:
        try:
            rows = json.loads(path.read_text())["rows"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            fail(f"{path}: not a benchmarks/scans.py result ({error})")
        for row in rows:
            try:
                if row.get("mass_kg") is None:
                    continue
                if "clean_features" not in row:
                    fail(f"{path}: saved without features (a scans.py run since 2026-12-24 keeps them)")
                judged = [(preset, res) for preset, res in row["presets"].items() if "follows_simulator" in res]
                if "clean_sim_category" in row:
                    judged.append((OWN, {"features": row["clean_features"],
                                         "sim_category": row["clean_sim_category"]}))
            except (KeyError, AttributeError, TypeError) as error:
                fail(f"{path}: a row without {error} (a scans.py --simulate run since 2026-12-24 keeps features)")
            for kind, res in judged:
                if (kind, row["name"]) in seen:
                    continue
                seen.add((kind, row["name"]))
                out.append({"kind": kind, "tool": row["name"], "family": tool_family(tool_class(row["name"])),
                            "features": res.get("features"), "sim_category": res.get("sim_category")})
    if not out:
        fail("the runs hold no rated copies simulated (run scans.py with --simulate)")
    return out


def judged(items: list[dict], predictors: list[Predictor]) -> tuple[np.ndarray, int]:
    """(copies, shares): whether each copy's category at each share is the simulator's (a copy the fit could
    not model, without features, disagrees at every share, as ``scans.py`` counts it); and how many copies a
    fold that never saw their family judged."""
    spec = task_spec(predictors[0].task)
    agree = np.zeros((len(items), len(COST_SHARES)), bool)
    held_out = 0
    for i, item in enumerate(items):
        if item["features"] is None:
            continue
        predictor, unseen = choose_predictor(predictors, tool_class(item["tool"]))
        held_out += unseen
        missing = sorted(set(predictor.inputs) - set(item["features"]))
        if missing:
            fail(f"{item['tool']} ({item['kind']}): its saved features lack {', '.join(missing)}, which "
                 f"{predictor.name} reads")
        x = np.array([[float(item["features"][n]) for n in predictor.inputs]])
        for j, depth in enumerate(np.clip(predictor.predict_shares(x, COST_SHARES)[:, 0], *spec.outcome_bounds)):
            agree[i, j] = spec.category(float(depth)) == item["sim_category"]
    return agree, held_out


def family_folds(items: list[dict], agree: np.ndarray) -> tuple[np.ndarray, Counter]:
    """Each copy judged at the share chosen on the other families' copies, and how often each share was."""
    families = np.array([item["family"] for item in items])
    held = np.zeros(len(items), bool)
    chosen: Counter = Counter()
    for family in sorted(set(families)):
        others = agree[families != family].mean(axis=0)
        best = max(range(len(COST_SHARES)), key=lambda j: (others[j], COST_SHARES[j]))
        chosen[COST_SHARES[best]] += 1
        held[families == family] = agree[families == family, best]
    return held, chosen


def table(items: list[dict], agree: np.ndarray, held: np.ndarray) -> str:
    kinds = defaultdict(list)
    for i, item in enumerate(items):
        kinds[item["kind"]].append(i)
    kinds["all"] = list(range(len(items)))
    lines = ["| copies | n | " + " | ".join(f"share {s:g}" for s in COST_SHARES) + " | chosen by family folds |",
             "|---|---:|" + "---:|" * (len(COST_SHARES) + 1)]
    for kind, index in kinds.items():
        cells = " | ".join(f"{100 * agree[index, j].mean():.0f}%" for j in range(len(COST_SHARES)))
        lines.append(f"| {kind} | {len(index)} | {cells} | **{100 * held[index].mean():.0f}%** |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="benchmarks/scans.py --simulate --out results")
    parser.add_argument("--store", required=True, help="the store whose MB+IM fold ensembles judge the copies")
    parser.add_argument("--out", type=Path, help="write the per-copy verdicts and the choice as JSON")
    args = parser.parse_args()
    from storage.registry import fold_groups

    predictors = fold_groups([OURS], args.store)[OURS]
    if len(predictors) == 1:
        fail(f"--store {args.store}: its {OURS} has no fold ensembles (train it with --folds)")
    if predictors[0].offset is None or not predictors[0].offset_bounds:
        fail(f"--store {args.store}: its {OURS} learns no bounded cost on an offset")
    items = copies(args.runs)
    agree, held_out = judged(items, predictors)
    held, chosen = family_folds(items, agree)
    print(f"MB+IM's category = the simulator's, with a share of its learnt cost taken ({len(items)} copies of "
          f"{len({i['tool'] for i in items})} tools, {len({i['family'] for i in items})} families; "
          f"{held_out} judged by a fold that never saw their family):\n")
    print(table(items, agree, held))
    print("\nshares chosen by family folds: " + ", ".join(f"{s:g} for {n}" for s, n in sorted(chosen.items())))
    if args.out:
        args.out.write_text(json.dumps({"shares": COST_SHARES, "chosen": {str(s): n for s, n in chosen.items()},
                                        "copies": [{k: v for k, v in item.items() if k != "features"}
                                                   | {"agrees": agree[i].tolist(), "held_out_agrees": bool(held[i])}
                                                   for i, item in enumerate(items)]}, indent=1))


if __name__ == "__main__":
    main()

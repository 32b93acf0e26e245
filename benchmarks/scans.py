"""Benchmark the pipeline on scan-like copies of the labelled ToolWeb clouds (affordance_core.scans).

Each of the 88 ToolWeb clouds with ``segm`` labels is scanned under a few
seeded presets (below; the seed of a cloud is the CRC-32 of its name, so
every preset looks from the same azimuths), and each copy, its labels
dropped, goes through the product's own steps:

- segmentation, ``segment(..., auto=True)``: the Rand index against the
  labels the scan carried from the source, the number of segments, and CPU
  seconds (``time.process_time``, one BLAS/OpenMP thread);
- pair choice: the most plausible (grasp, action) pair of the segmented copy
  (``assembly.tool_pairs``, natural grip), each segment named by the source
  label most of its points carry, against the pair the clean cloud's own
  labels give (a one-part tool's pair is of its halves: a segment is named
  by the half of the clean cloud most of it lies in);
- MB+IM (the shipped predictor, ``storage.registry.load_predictor``; with
  ``--store DIR``, the store's newest MB+IM and its fold ensembles, each tool
  judged by the fold that held its family out, as ``affordance evaluate``
  does) at that pair, with the tool's measured mass from ToolWeb's hammering CSV: its
  category against the clean cloud's (file labels), for the tools the CSV
  rates.

With ``--simulate`` each rated copy is also simulated (10 trials) at the
pair it was judged at, and the table says how often MB+IM's category equals
the simulator's there: whether the predictor follows its simulator off the
clouds it was trained beside; beside it, how often the ideal blow's does
(``strike.ideal_blow``, scored as the simulator scores a blow: nothing
learnt, so no family is held out). ``--out`` keeps, per copy, the
simulator's depth and trial statuses beside the ideal depth and how far
the tool can move down before a part of it meets the box
(``strike.box_clearance_m``); the table also says how often the ideal
blow stopped there (a miss where a part reaches into the box) follows the
simulator. It also keeps each copy's features at its pair (what a predictor
reads), so ``--rescore`` judges a saved run by another MB+IM in seconds:
the segmentation, pair and trials do not depend on the predictor.

``clean`` is the ToolWeb cloud itself (segmented anew, so its row is the
baseline the scans lose against). ``sl_2v_mesh`` is ``sl_2v`` as a scanner's
software delivers it, a mesh of the range images, loaded as any mesh is
(``MESH_PRESETS``). Scan seconds are CPU seconds too.

    PYTHONPATH=. python benchmarks/scans.py --out /tmp/scans_bench.json
    PYTHONPATH=. python benchmarks/scans.py --limit 10 --presets clean,sl_1v
    PYTHONPATH=. python benchmarks/scans.py --no-predictor   # segmentation and pairs only
    PYTHONPATH=. python benchmarks/scans.py --presets clean,sl_2v_30k --simulate   # MB+IM against the simulator
    PYTHONPATH=. python benchmarks/scans.py --presets clean,sl_2v_30k --simulate --store DIR   # held-out folds
    PYTHONPATH=. python benchmarks/scans.py --shard 0/2 --out /tmp/s0.json &   # two processes ...
    PYTHONPATH=. python benchmarks/scans.py --shard 1/2 --out /tmp/s1.json
    PYTHONPATH=. python benchmarks/scans.py --merge /tmp/s0.json,/tmp/s1.json   # ... one table
    PYTHONPATH=. python benchmarks/scans.py --rescore RUN.json --store OTHER   # another MB+IM, same copies
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
import zlib  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from affordance_core.assembly import tool_pairs  # noqa: E402
from affordance_core.cloud import ToolCloud  # noqa: E402
from affordance_core.evaluation import rand_index, read_labels, tool_class  # noqa: E402
from affordance_core.features import feature_row  # noqa: E402
from affordance_core.io import load_tool  # noqa: E402
from affordance_core.learning import OURS  # noqa: E402
from affordance_core.mass import tool_mass  # noqa: E402
from affordance_core.parts import split_single_part  # noqa: E402
from affordance_core.scanners import ScanSpec  # noqa: E402
from affordance_core.scans import save_scan_mesh, scan  # noqa: E402
from affordance_core.scoring import predict_rows, simulate_pairs  # noqa: E402
from affordance_core.segmentation import segment  # noqa: E402
from affordance_core.strike import scored_depth_m  # noqa: E402
from affordance_core.task import DEFAULT_TASK, task_spec  # noqa: E402
from affordance_core.judging import choose_predictor  # noqa: E402

TOOLWEB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "toolweb"
PRESETS: dict[str, dict | None] = {
    "clean": None,
    "ideal_3v": {"scanner": "ideal", "n_views": 3, "n_points": 20_000},  # occlusion and resampling only
    "sl_1v": {"scanner": "structured_light", "n_views": 1},
    "sl_3v": {"scanner": "structured_light", "n_views": 3, "n_points": 20_000},
    "tof_2v": {"scanner": "time_of_flight", "n_views": 2, "n_points": 20_000},
    "sl_2v_5k": {"scanner": "structured_light", "n_views": 2, "n_points": 5_000},
    "sl_2v_30k": {"scanner": "structured_light", "n_views": 2, "n_points": 30_000},
    "sl_2v": {"scanner": "structured_light", "n_views": 2},  # the camera's own density, not resampled
    "sl_2v_mesh": {"scanner": "structured_light", "n_views": 2},  # sl_2v's range images as a mesh (MESH_PRESETS)
}
"""Every scan at 0.7 m, 60 degrees above the table, 2% of the surface in 3 holes. sl_1v and sl_2v keep the
camera's own density (a Kinect v1 gives a big tool 20k points, a fork 2k); the other merged views are
resampled to 20,000 points (a merged scan is thinned in practice; three views would give up to 70k), or to
5k and 30k. Where that asks for more points than the camera gives, the image is made finer than the source
cloud's sampling, and neighbouring pixels land on one source point's flat surfel: a small tool's 30k copy
is a mosaic of flat patches no camera makes (surface variation 0 at 5 neighbours, where its own-density
scan reads 0.03)."""
MESH_PRESETS = {"sl_2v_mesh"}
"""Presets delivered as a scanner's software writes them: the range images triangulated (``scans.scan_mesh``),
written as a PLY and loaded as ``affordance`` loads any mesh (``io.load_tool``: 30,000 samples spread by area,
each with its face's normal and label)."""
DISTANCE_M = 0.7


def cloud_seed(name: str) -> int:
    return zlib.crc32(name.encode())


def spec_for(preset: str, name: str) -> ScanSpec | None:
    settings = PRESETS[preset]
    return None if settings is None else ScanSpec(distance_m=DISTANCE_M, seed=cloud_seed(name), **settings)


def scan_copy(cloud: ToolCloud, preset: str, name: str) -> ToolCloud:
    """The preset's scan-like copy of the cloud (the cloud itself for ``clean``), labels carried from the source."""
    spec = spec_for(preset, name)
    if spec is None:
        return cloud
    if preset not in MESH_PRESETS:
        return scan(cloud, spec)
    with tempfile.TemporaryDirectory(prefix="scan-mesh-") as folder:
        return load_tool(save_scan_mesh(cloud, spec, Path(folder) / f"{name}.ply"))


def true_pair(pairs, truth: np.ndarray) -> tuple[int, int]:
    """The natural pair of a segmented copy, each segment named by the source label most of it carries."""
    grasp, action = next(iter(pairs.models))
    labels = pairs.cloud.labels

    def majority(segment_label):
        values, counts = np.unique(truth[labels == segment_label], return_counts=True)
        return int(values[np.argmax(counts)])

    return majority(grasp), majority(action)


def pair_truth(clean: ToolCloud, scanned: ToolCloud) -> np.ndarray:
    """The labels a scanned copy's pair is named by: the source's parts, or for a one-part tool the halves
    its clean cloud's pair was chosen from (``parts.split_single_part``), at each point's nearest source
    point."""
    if len(clean.part_labels) > 1:
        return scanned.labels
    _, nearest = cKDTree(clean.points).query(scanned.points)
    return split_single_part(clean).labels[nearest]


def judge(cloud: ToolCloud, mass_kg: float | None, predictor, simulate: bool = False) -> dict:
    """The natural pair of a labelled cloud and MB+IM's category there (None without a mass), and with
    ``simulate`` the simulator's category at that pair (``scoring.simulate_pairs``, 10 trials)."""
    pairs = (tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg)) if mass_kg
             else tool_pairs(cloud, density_kg_m3=7900.0))
    pair = next(iter(pairs.models))
    out = {"pair": pair, "pairs": pairs, "features": feature_row(pairs.models[pair])}
    if predictor is not None and mass_kg is not None:
        p = predict_rows([out["features"]], predictor)[0]
        out.update(category=p.category, depth_m=p.outcome)
        if simulate:
            trials = simulate_pairs(pairs)[pair]
            # the feature row holds the ideal blow and the box's clearance (strike.blow_and_clearance)
            blow_m, clearance_m = out["features"]["blow_depth_m"], out["features"]["box_clearance_m"]
            out.update(sim_category=trials.category, sim_depth_m=trials.score, sim_statuses=list(trials.statuses),
                       ideal_depth_m=scored_depth_m(blow_m), clearance_m=clearance_m)
            out["ideal_category"] = task_spec(DEFAULT_TASK).category(out["ideal_depth_m"])
            out["stopped_category"] = task_spec(DEFAULT_TASK).category(scored_depth_m(blow_m, stop_m=clearance_m))
    return out


def run_one(path: Path, presets: list[str], masses: dict[str, float], predictors,
            simulate: bool = False) -> dict | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # re-estimated normals and one-segment clouds: counted, not shown
        clean = load_tool(path)
        if clean.labels is None:
            return None
        name = path.name.removesuffix("_3dwh.ply")
        predictor, held_out = (None, False) if predictors is None else choose_predictor(predictors,
                                                                                         tool_class(path.name))
        mass = masses.get(path.stem)
        reference = judge(clean, mass, predictor, simulate)
        row = {"name": name, "points": len(clean), "true_segments": int(len(clean.part_labels)),
               "mass_kg": mass, "predictor": None if predictor is None else predictor.name,
               "family_held_out": held_out, "clean_pair": list(reference["pair"]),
               "clean_category": reference.get("category"), "clean_features": reference["features"],
               "presets": {}}
        if "sim_category" in reference:  # the simulator at the file's own labels' pair (mbim_cost_share.py)
            row.update(clean_sim_category=reference["sim_category"], clean_sim_depth_m=reference["sim_depth_m"])
        for preset in presets:
            start = time.process_time()
            scanned = scan_copy(clean, preset, name)
            scan_s = time.process_time() - start
            start = time.process_time()
            labels = segment(scanned.replace(labels=None), auto=True)
            seg_s = time.process_time() - start
            result = {"points": len(scanned), "scan_s": scan_s, "seg_s": seg_s,
                      "rand": rand_index(labels, scanned.labels), "segments": int(labels.max() + 1),
                      "true_segments": int(len(scanned.part_labels))}
            try:
                verdict = judge(scanned.replace(labels=labels + 1), mass, predictor, simulate)
                result["pair"] = list(true_pair(verdict["pairs"], pair_truth(clean, scanned)))
                result["pair_agrees"] = result["pair"] == row["clean_pair"]
                result["features"] = verdict["features"]  # what a predictor reads there: rescored without a rerun
                if "category" in verdict:
                    result.update(category=verdict["category"], depth_m=verdict["depth_m"],
                                  category_agrees=verdict["category"] == row["clean_category"])
                if "sim_category" in verdict:
                    result.update(sim_category=verdict["sim_category"], sim_depth_m=verdict["sim_depth_m"],
                                  sim_statuses=verdict["sim_statuses"], ideal_depth_m=verdict["ideal_depth_m"],
                                  clearance_m=verdict["clearance_m"],
                                  follows_simulator=verdict["category"] == verdict["sim_category"],
                                  ideal_follows_simulator=verdict["ideal_category"] == verdict["sim_category"],
                                  stopped_follows_simulator=verdict["stopped_category"] == verdict["sim_category"])
            except ValueError as err:  # a copy the fit cannot model counts as a disagreement, and says why
                result.update(error=str(err), pair_agrees=False)
                if mass is not None and predictor is not None:
                    result["category_agrees"] = False
                    if simulate:
                        result["follows_simulator"] = result["ideal_follows_simulator"] = False
                        result["stopped_follows_simulator"] = False
            row["presets"][preset] = result
    return row


def rescored(row: dict, predictors) -> dict:
    """A saved row judged by another MB+IM (the fold that never saw the row's family, as ``run_one``
    chooses) from the features saved at each copy's pair: its segmentation, pair and trials are the saved
    run's, which are the same for any predictor, so only MB+IM's verdicts change."""
    predictor, held_out = choose_predictor(predictors, tool_class(row["name"]))
    out = dict(row, predictor=predictor.name, family_held_out=held_out, presets={})
    if row["mass_kg"] is not None:
        out["clean_category"] = predict_rows([row["clean_features"]], predictor)[0].category
    for preset, result in row["presets"].items():
        result = dict(result)
        if row["mass_kg"] is not None and "features" in result:
            p = predict_rows([result["features"]], predictor)[0]
            result.update(category=p.category, depth_m=p.outcome, category_agrees=p.category == out["clean_category"])
            if "sim_category" in result:
                result["follows_simulator"] = p.category == result["sim_category"]
        out["presets"][preset] = result
    return out


def held_out_line(rows: list[dict]) -> None:
    rated = [r for r in rows if r["mass_kg"] is not None and r["predictor"] is not None]
    if rated:
        print(f"{OURS} judged {sum(r['family_held_out'] for r in rated)} of {len(rated)} rated clouds with a "
              f"predictor that never saw their family ({', '.join(sorted({r['predictor'] for r in rated}))})")


def table(rows: list[dict], presets: list[str]) -> str:
    lines = ["| preset | clouds | points (median) | true parts seen | Rand auto | segments | pair agrees | "
             "MB+IM category agrees (rated) | mean abs category change | MB+IM = simulator (rated) | "
             "ideal blow = simulator | the same stopped where the tool meets the box | scan s | segment s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for preset in presets:
        results = [r["presets"][preset] for r in rows]
        rated = [(res, r) for res, r in zip(results, rows) if "category_agrees" in res]
        change = [abs(res["category"] - r["clean_category"]) for res, r in rated if "category" in res]
        agree = (f"{100 * np.mean([res['category_agrees'] for res, _ in rated]):.0f}% ({len(rated)})"
                 if rated else "-")
        simulated = [res["follows_simulator"] for res in results if "follows_simulator" in res]
        follows = f"{100 * np.mean(simulated):.0f}% ({len(simulated)})" if simulated else "-"
        ideal = [res["ideal_follows_simulator"] for res in results if "ideal_follows_simulator" in res]
        follows += f" | {100 * np.mean(ideal):.0f}%" if ideal else " | -"
        stopped = [res["stopped_follows_simulator"] for res in results if "stopped_follows_simulator" in res]
        follows += f" | {100 * np.mean(stopped):.0f}%" if stopped else " | -"
        lines.append(_row(preset, results, rated, change, agree, follows))
    return "\n".join(lines)


def _row(preset, results, rated, change, agree, follows) -> str:
    def mean(key):
        return np.mean([x[key] for x in results])

    return (f"| {preset} | {len(results)} | {np.median([x['points'] for x in results]):.0f} | "
            f"{mean('true_segments'):.2f} | {mean('rand'):.3f} | {mean('segments'):.2f} | "
            f"{100 * mean('pair_agrees'):.0f}% | {agree} | {np.mean(change) if change else float('nan'):.2f} | "
            f"{follows} | {mean('scan_s'):.2f} | {mean('seg_s'):.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=TOOLWEB, help="ToolWeb folder")
    parser.add_argument("--limit", type=int, default=None, help="only the first N labelled clouds")
    parser.add_argument("--only", default="", help="comma-separated name prefixes (e.g. hammer,mallet)")
    parser.add_argument("--presets", default=",".join(PRESETS), help=f"comma-separated, of {', '.join(PRESETS)}")
    parser.add_argument("--no-predictor", action="store_true", help="skip MB+IM's categories")
    parser.add_argument("--simulate", action="store_true",
                        help="also simulate each rated copy at its pair: how often MB+IM's category is the simulator's")
    parser.add_argument("--store", default=None, help="use this store's MB+IM and its fold ensembles (held out "
                                                      "by family) instead of the shipped MB+IM")
    parser.add_argument("--shard", default="0/1", metavar="I/N", help="only every N-th labelled file from the I-th")
    parser.add_argument("--merge", default="", metavar="A.json,B.json", help="instead: the table of saved runs")
    parser.add_argument("--rescore", type=Path, default=None, metavar="RUN.json",
                        help="instead: a saved run's copies judged by --store's MB+IM, from their saved features")
    parser.add_argument("--out", type=Path, default=None, help="write per-cloud results as JSON")
    args = parser.parse_args()
    if args.merge:
        runs = [json.loads(Path(p).read_text()) for p in args.merge.split(",") if p]
        rows = sorted((r for run in runs for r in run["rows"]), key=lambda r: r["name"])
        presets = [p for p in runs[0]["presets"] if all(p in r["presets"] for r in rows)]
        print(table(rows, presets))
        print(f"\n{len(rows)} clouds x {len(presets)} presets")
        return
    try:
        shard, shards = (int(x) for x in args.shard.split("/"))
        if not 0 <= shard < shards:
            raise ValueError
    except ValueError:
        parser.error(f"--shard: expected I/N with 0 <= I < N, got {args.shard}")
    presets = [p for p in args.presets.split(",") if p]
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        parser.error(f"unknown presets: {', '.join(unknown)} (known: {', '.join(PRESETS)})")
    predictors = None
    masses: dict[str, float] = {}
    if not args.no_predictor:
        from storage.registry import fold_groups

        predictors = fold_groups([OURS], args.store)[OURS]
        if args.store and len(predictors) == 1:
            parser.error(f"--store {args.store}: its {OURS} has no fold ensembles (train it with --folds)")
    if args.rescore:
        try:
            saved = json.loads(args.rescore.read_text())
            rows, presets = saved["rows"], list(saved["presets"])
            features = [r["clean_features"] for r in rows] + [res["features"] for r in rows
                                                              for res in r["presets"].values() if "features" in res]
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
            parser.error(f"--rescore {args.rescore}: not a scans.py run saved with its features (scans.py since "
                         f"2026-12-24 keeps them): {error!r}")
        missing = sorted({n for p in predictors or [] for n in p.inputs} - set.intersection(*map(set, features)))
        if predictors is None or missing:
            parser.error(f"--rescore {args.rescore}: needs a predictor whose inputs the run saved"
                         f"{' (missing: ' + ', '.join(missing) + ')' if missing else ''}")
        rows = [rescored(r, predictors) for r in rows]
        print(table(rows, presets))
        judge = args.store or "the default store's (AFFORDANCE_HOME), else the shipped,"
        print(f"\n{len(rows)} clouds x {len(presets)} presets of {args.rescore}, judged by {judge} {OURS}")
        held_out_line(rows)
        if args.out:
            args.out.write_text(json.dumps(dict(saved, rows=rows), indent=1))
        return
    if not args.no_predictor:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the CSV's eight misnamed rows: left out, as the evaluation does
            tools, _ = read_labels(args.data / "groundtruth_hammering_nail.csv", args.data)
        masses = {t.path.stem: t.mass_kg for t in tools}

    prefixes = [p for p in args.only.split(",") if p]
    rows, started = [], time.perf_counter()
    for index, path in enumerate(sorted(args.data.glob("*_3dwh.ply"))):
        if prefixes and not any(path.name.startswith(p) for p in prefixes):
            continue
        if index % shards != shard:
            continue
        if args.limit and len(rows) >= args.limit:
            break
        row = run_one(path, presets, masses, predictors, args.simulate)
        if row is None:
            continue
        rows.append(row)
        print(f"{row['name']:16s} " + "  ".join(
            f"{p} {r['rand']:.3f}/{r['segments']}{'' if r['pair_agrees'] else ' pair!'}"
            f"{' cat!' if r.get('category_agrees') is False else ''}" for p, r in row["presets"].items()),
            flush=True)
    if not rows:
        raise SystemExit(f"no labelled clouds under {args.data}")
    print()
    print(table(rows, presets))
    print(f"\n{len(rows)} clouds x {len(presets)} presets in {time.perf_counter() - started:.0f} s wall")
    held_out_line(rows)
    if args.out:
        args.out.write_text(json.dumps({"presets": {p: PRESETS[p] for p in presets}, "distance_m": DISTANCE_M,
                                        "rows": rows}, indent=1))


if __name__ == "__main__":
    main()

"""Judging predictors the thesis' way (chapter 7): against human ratings and against the simulator.

Per tool: each predictor's outcome (a nail's depth, a share of the pancake
lifted, grains held: the task's) and category, the simulator's own result and
the human rating. Per predictor (and for the simulator, hammering's ideal blow and two baselines):
mean absolute category difference (the thesis' "accuracy", lower is better),
exact and within-one agreement, Spearman of outcome against rating, and mean
absolute category difference from the simulator. The baselines never see a
rating: the majority class and mass thresholds are fitted on the simulated
training rows only.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordance_core.categories import CATEGORY_NAMES
from affordance_core.errors import ToolDataWarning, ToolInputError
from affordance_core.io import FORMATS, atomic_path
from affordance_core.task import DEFAULT_TASK

BASELINES = ("majority", "mass-only")
IDEAL_BLOW = "ideal-blow"
"""Hammering's judge worked out by hand (``strike.ideal_score_m``): physics, nothing learnt, no simulator."""


def reference_judges(task: str) -> tuple[str, ...]:
    """The judges a report shows beside a task's predictors: its simulator, hammering's ideal blow and the
    baselines."""
    return ("simulator", *((IDEAL_BLOW,) if task == DEFAULT_TASK else ()), *BASELINES)


_CLASS_SPELLING = {"fyingpan": "fryingpan"}  # ToolWeb's own spelling of one file


def tool_class(name: str) -> str:
    """A tool's class from its name: ``hammer_3_3dwh`` -> ``hammer`` (ToolWeb's naming), else the name."""
    stem = re.sub(r"(_\d+)?(_3dwh)?$", "", Path(name).stem.lower())
    return _CLASS_SPELLING.get(stem, stem)


_FAMILIES = {"mallet": "hammer", "skillet": "fryingpan", "pen": "pencil", "tablespoon": "spoon",
             "breadknife": "knife", "chineseknife": "knife", "kitchenknife": "knife", "tableknife": "knife",
             "meshspatula": "spatula"}
"""Classes that are the same kind of tool under another name: they are held out together."""


def tool_family(name: str) -> str:
    """The family a tool's class belongs to (``mallet`` -> ``hammer``), so near-synonyms fold together."""
    cls = tool_class(name)
    return _FAMILIES.get(cls, cls)


def class_folds(names: Sequence[str], folds: int) -> list[list[str]]:
    """Tool classes of ``names`` dealt into ``folds`` groups: whole families (``tool_family``) dealt round
    robin in sorted order, so a class and its near-synonyms are held out together."""
    families = sorted({tool_family(n) for n in names})
    groups = [families[i::folds] for i in range(folds) if families[i::folds]]
    classes = sorted({tool_class(n) for n in names})
    return [[c for c in classes if _FAMILIES.get(c, c) in group] for group in groups]


@dataclass(frozen=True)
class LabelledTool:
    """One row of a labels CSV: the tool file, its measured mass (kg) and human rating (1-4)."""

    path: Path
    mass_kg: float
    rating: int


def read_labels(csv_path: str | Path, tools_dir: str | Path) -> tuple[list[LabelledTool], list[str]]:
    """Rows ``file,mass_kg,rating[,...]`` (a header row is allowed; ToolWeb's CSVs have none), and the
    rows naming no file in ``tools_dir``.

    File names match the tool files case-insensitively, with or without
    ``.ply``; a row repeated exactly is read once. Rows whose file is missing
    and those of a tool listed twice with different values are left out,
    returned as ``"<csv>:<line>: <name>"`` and warned about
    (``ToolDataWarning``), never guessed at: ToolWeb's CSV names eight tools
    that its folder numbers differently and lists Tablefork_12 twice. A bad
    mass or a rating outside 1-4 raises ``ToolInputError`` naming the CSV and
    line.
    """
    csv_path, tools_dir = Path(csv_path), Path(tools_dir)
    if not csv_path.is_file():
        raise ToolInputError(csv_path, "no such labels file")
    if not tools_dir.is_dir():
        raise ToolInputError(tools_dir, "no such tools folder")
    files = {p.name.lower(): p for p in tools_dir.iterdir() if p.is_file() and p.suffix.lower() in FORMATS}
    stems = {p.stem.lower(): p for p in files.values()}
    rows: dict[Path, LabelledTool] = {}
    unmatched: list[str] = []
    conflicting: set[Path] = set()
    for number, fields in _csv_rows(csv_path):
        where = f"{csv_path}:{number}"
        if len(fields) < 3:
            raise ToolInputError(where, "expected file,mass_kg,rating")
        path = files.get(fields[0].lower()) or stems.get(fields[0].lower().removesuffix(".ply"))
        if path is None:
            unmatched.append(f"{where}: {fields[0]}")
            continue
        try:
            mass, rating = float(fields[1]), int(fields[2])
        except ValueError:
            raise ToolInputError(where, f"mass and rating must be numbers, got {fields[1]!r}, {fields[2]!r}") from None
        if not mass > 0 or rating not in CATEGORY_NAMES:
            raise ToolInputError(where, f"mass must be > 0 and rating 1-4, got {mass}, {rating}")
        if path in conflicting or (path in rows and (rows[path].mass_kg, rows[path].rating) != (mass, rating)):
            conflicting.add(path)
            unmatched.append(f"{where}: {fields[0]} (listed again with other values)")
            continue
        rows[path] = LabelledTool(path, mass, rating)
    for path in conflicting:
        del rows[path]
    if not rows:
        raise ToolInputError(csv_path, f"names no tool file in {tools_dir}")
    if unmatched:
        warnings.warn(f"{csv_path}: {len(unmatched)} rows left out (no such file in {tools_dir}, or a tool listed "
                      "twice with different values): " + ", ".join(u.split(": ", 1)[1] for u in unmatched),
                      ToolDataWarning, stacklevel=2)
    return sorted(rows.values(), key=lambda t: t.path.name.lower()), unmatched


def _csv_rows(csv_path: Path) -> Iterator[tuple[int, list[str]]]:
    """(line number, stripped fields) of each row, less blank rows and a ``file``/``tool``/``name`` header."""
    try:
        lines = csv_path.read_text().splitlines()
    except UnicodeDecodeError:
        raise ToolInputError(csv_path, "not a text CSV file") from None
    for number, line in enumerate(lines, start=1):
        fields = [f.strip() for f in line.split(",")]
        if fields[0] and not (number == 1 and fields[0].lower() in ("file", "tool", "name")):
            yield number, fields


def read_masses(csv_path: str | Path) -> dict[str, float]:
    """File stem (lower case, any extension dropped) -> measured mass (kg), from rows ``file,mass_kg[,...]``.

    A file listed with two different masses is left out, with a ``ToolDataWarning``.
    """
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise ToolInputError(csv_path, "no such masses file")
    masses: dict[str, float] = {}
    conflicting: set[str] = set()
    for number, fields in _csv_rows(csv_path):
        try:
            mass = float(fields[1])
        except (IndexError, ValueError):
            raise ToolInputError(f"{csv_path}:{number}", "expected file,mass_kg with a number for the mass") from None
        if not mass > 0:
            raise ToolInputError(f"{csv_path}:{number}", f"mass must be > 0, got {mass}")
        key = Path(fields[0]).stem.lower()
        if key in masses and masses[key] != mass:
            conflicting.add(key)
        masses[key] = mass
    for key in conflicting:
        del masses[key]
    if conflicting:
        warnings.warn(f"{csv_path}: {', '.join(sorted(conflicting))} listed with different masses, left out",
                      ToolDataWarning, stacklevel=2)
    if not masses:
        raise ToolInputError(csv_path, "holds no masses")
    return masses


# ------------------------------------------------------------------ baselines
def majority_category(categories: Sequence[int]) -> int:
    """The most common category (the smallest among ties)."""
    return int(np.bincount(np.asarray(categories, dtype=int), minlength=5).argmax())


def fit_mass_thresholds(mass_kg: Sequence[float], categories: Sequence[int]) -> list[float]:
    """Three increasing mass thresholds (kg) that best reproduce ``categories`` (1-4) from mass alone.

    Exhaustive over candidate cut points (quantiles of the masses), maximising
    exact agreement, then minimising mean absolute difference.
    """
    mass, cats = np.asarray(mass_kg, float), np.asarray(categories, int)
    candidates = np.unique(np.quantile(mass, np.linspace(0, 1, 41)))
    candidates = np.concatenate([[-np.inf], candidates, [np.inf]])
    best, best_key = [np.inf] * 3, (-1.0, 0.0)
    for i, t1 in enumerate(candidates):
        for j in range(i, len(candidates)):
            t2 = candidates[j]
            for t3 in candidates[j:]:
                pred = 1 + (mass > t1).astype(int) + (mass > t2) + (mass > t3)
                key = (float(np.mean(pred == cats)), -float(np.mean(np.abs(pred - cats))))
                if key > best_key:
                    best, best_key = [float(t1), float(t2), float(t3)], key
    return best


def mass_category(mass_kg: float, thresholds: Sequence[float]) -> int:
    """Category 1-4 from mass and ``fit_mass_thresholds``' cut points."""
    return 1 + int(sum(mass_kg > t for t in thresholds))


# ------------------------------------------------------------------ metrics
def agreement(predicted: Sequence[int], reference: Sequence[int]) -> dict[str, float]:
    """Mean absolute category difference, exact and within-one agreement."""
    p, r = np.asarray(predicted, int), np.asarray(reference, int)
    diff = np.abs(p - r)
    return {"mean_abs_category_diff": float(diff.mean()), "exact": float(np.mean(diff == 0)),
            "within_one": float(np.mean(diff <= 1))}


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman rank correlation (NaN when either side is constant)."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).statistic)


def summarise(tools: Sequence[Mapping], judges: Sequence[str], key: str) -> dict[str, dict]:
    """Per judge (predictor, ``simulator``, baseline): agreement with ratings and with the simulator.

    ``tools``: rows with ``rating`` and, per judge, ``judges[name]`` {category,
    the outcome under ``key`` (``task.TaskSpec.key``; a baseline has none)}.
    """
    ratings = [t["rating"] for t in tools]
    sim_cats = [t["judges"]["simulator"]["category"] for t in tools]
    out = {}
    for name in judges:
        cats = [t["judges"][name]["category"] for t in tools]
        outcomes = [t["judges"][name].get(key) for t in tools]
        entry = {"tools": len(tools), **agreement(cats, ratings)}
        entry["spearman_outcome_rating"] = spearman(outcomes, ratings) if None not in outcomes else float("nan")
        if name != "simulator":
            entry["vs_simulator"] = agreement(cats, sim_cats)
        out[name] = entry
    return out


def per_class(tools: Sequence[Mapping], judges: Sequence[str]) -> dict[str, dict]:
    """Mean absolute category difference from the rating, per tool class and judge."""
    classes: dict[str, list[Mapping]] = {}
    for t in tools:
        classes.setdefault(t["class"], []).append(t)
    return {c: {"tools": len(rows), **{j: agreement([r["judges"][j]["category"] for r in rows],
                                                   [r["rating"] for r in rows])["mean_abs_category_diff"]
                                       for j in judges}}
            for c, rows in sorted(classes.items())}


def rand_index(a: np.ndarray, b: np.ndarray) -> float:
    """Rand index of two labelings (N,): the share of point pairs on which they agree.

    From the contingency table, so exact and O(N): pairs together in both,
    plus pairs apart in both, over all pairs.
    """
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    if len(a) != len(b):
        raise ValueError(f"labelings differ in length: {len(a)} and {len(b)}")
    n = len(a)
    if n < 2:
        return 1.0
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    table = np.bincount(ia.ravel() * (ib.max() + 1) + ib.ravel()).astype(np.float64)

    def pairs(counts):
        return float(np.sum(counts * (counts - 1) / 2))

    total = n * (n - 1) / 2
    both, in_a, in_b = pairs(table), pairs(np.bincount(ia.ravel()).astype(float)), \
        pairs(np.bincount(ib.ravel()).astype(float))
    return (total + 2 * both - in_a - in_b) / total


# ------------------------------------------------------------------ report
def _fmt(v) -> str:
    if v is None:  # a NaN read back from report.json
        return "-"
    if isinstance(v, float):
        return "-" if np.isnan(v) else f"{v:.2f}"
    return str(v)


def report_outcome(task_name: str) -> dict:
    """What a report's outcomes are: the task, its key in each judge's entry, how the simulator scores its
    trials (``aggregate``: mode or mean), and how people read them."""
    from affordance_core.task import task_spec

    task = task_spec(task_name)
    return {"task": task.name, "name": task.outcome, "key": task.key, "aggregate": task.aggregate,
            "factor": task.display[0], "unit": task.display[1], "decimals": task.trial_decimals}


def report_markdown(report: Mapping) -> str:
    """The report's tables as Markdown: summary, per class, per tool."""
    judges, outcome = report["judges"], report["outcome"]
    seen = {n: p.get("tools_of_a_seen_family", 0) for n, p in report.get("predictors", {}).items()}
    honesty = ("Every tool was judged by nets that never trained on a ToolWeb tool of its family." if not any(seen.values())
               else "**Not held out:** " + ", ".join(f"{n} judged {c} tools with nets that trained on their family"
                                                     for n, c in seen.items() if c) + ".")
    lines = [f"# Evaluation, {outcome['task']}: {report['tools_dir']}", "",
             f"{len(report['tools'])} tools, labels {report['labels']}, each held by its "
             f"{report.get('pair_choice', 'most plausible pairs')}. Category difference: |judge - human rating|, "
             "lower is better (the thesis' accuracy). " + honesty, "",
             f"| judge | mean abs category diff | exact | within one | Spearman {outcome['name']}~rating | "
             "mean abs diff vs simulator |", "| --- | --- | --- | --- | --- | --- |"]
    for name in judges:
        s = report["summary"][name]
        vs = s.get("vs_simulator", {}).get("mean_abs_category_diff", float("nan"))
        lines.append(f"| {name} | {s['mean_abs_category_diff']:.2f} | {100 * s['exact']:.0f}% | "
                     f"{100 * s['within_one']:.0f}% | {_fmt(s['spearman_outcome_rating'])} | {_fmt(vs)} |")
    thesis = [j for j in ("HO", "HP+I", "HP-I") if j in report["summary"]]
    if len(thesis) == 3:
        ranked = sorted(thesis, key=lambda j: report["summary"][j]["mean_abs_category_diff"])
        mae = {j: report["summary"][j]["mean_abs_category_diff"] for j in thesis}
        holds = mae["HO"] > max(mae["HP+I"], mae["HP-I"])
        lines += ["", "The thesis' three, best first by mean abs category difference: "
                  + " < ".join(f"{j} ({mae[j]:.2f})" for j in ranked)
                  + f". The thesis found HO behind both HP predictors on other tools: "
                  f"{'so here too' if holds else 'not so here'}."]
    lines += ["", "## Per class (mean abs category difference from the rating)", "",
              "| class | tools | " + " | ".join(judges) + " |", "| --- | --- | " + " | ".join("---" for _ in judges) + " |"]
    for c, row in report["per_class"].items():
        lines.append(f"| {c} | {row['tools']} | " + " | ".join(f"{row[j]:.2f}" for j in judges) + " |")
    lines += ["", f"## Per tool (category, {outcome['name']} in {outcome['unit']})", "",
              "| tool | rating | " + " | ".join(judges) + " | grasp -> action |",
              "| --- | --- | " + " | ".join("---" for _ in judges) + " | --- |"]
    for t in report["tools"]:
        cells = []
        for j in judges:
            v = t["judges"][j]
            value = v.get(outcome["key"])
            cells.append(f"{v['category']}" + ("" if value is None else
                                               f" ({outcome['factor'] * value:.{outcome['decimals']}f})"))
        lines.append(f"| {t['tool']} | {t['rating']} | " + " | ".join(cells) + f" | {t['grasp_part']} -> "
                     f"{t['action_part']} |")
    if report.get("errors"):
        lines += ["", "## Tools that could not be judged", ""] + [f"- {e}" for e in report["errors"]]
    return "\n".join(lines) + "\n"


def _label(report: Mapping, judge: str) -> str:
    """A judge as a chart names it: a predictor without its task (``SO@lifting_pancake`` is ``SO``), as the
    chart's title says the task."""
    return judge.removesuffix(f"@{report['outcome']['task']}")


def plot_per_tool(report: Mapping, path: Path, judges: Sequence[str], tools_per_row: int = 27) -> Path:
    """Grouped bars per tool: |category - rating| for each judge (thesis figures 7.5 and 7.11), in rows of
    ``tools_per_row`` tools."""
    from affordance_core.render import pyplot, save_png

    plt = pyplot()
    tools = report["tools"]
    rows = max(1, -(-len(tools) // tools_per_row))
    width = 0.8 / len(judges)
    fig, axes = plt.subplots(rows, 1, figsize=(16, 2.4 * rows + 1.0), dpi=100, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, ax in enumerate(axes[:, 0]):
        chunk = tools[row * tools_per_row:(row + 1) * tools_per_row]
        x = np.arange(len(chunk))
        for k, name in enumerate(judges):
            diff = [abs(t["judges"][name]["category"] - t["rating"]) for t in chunk]
            mae = report["summary"][name]["mean_abs_category_diff"]
            ax.bar(x + (k - (len(judges) - 1) / 2) * width, diff, width, color=colours[k % len(colours)],
                   label=f"{_label(report, name)} (mean {mae:.2f})")
        ax.set_xticks(x, [t["tool"].removesuffix("_3dwh") for t in chunk], rotation=60, ha="right", fontsize=7)
        ax.set_yticks([0, 1, 2, 3])
        ax.set_ylim(0, 3.2)
        ax.set_xlim(-0.6, tools_per_row - 0.4)
        ax.set_ylabel("|cat - rating|", fontsize=8)
    axes[0, 0].legend(fontsize=7, ncol=len(judges), loc="upper left", bbox_to_anchor=(0, 1.35))
    fig.suptitle(f"{report['outcome']['task']}: per-tool category difference from the human rating, {len(tools)} "
                 "tools (lower is better)",
                 fontsize=10, y=0.995)
    fig.tight_layout()
    return save_png(fig, path)


def plot_summary(report: Mapping, path: Path, judges: Sequence[str]) -> Path:
    """Bars per judge: mean absolute category difference and exact agreement with the human ratings."""
    from affordance_core.render import pyplot, save_png

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110)
    names = list(judges)
    mae = [report["summary"][n]["mean_abs_category_diff"] for n in names]
    exact = [100 * report["summary"][n]["exact"] for n in names]
    references = reference_judges(report.get("task", DEFAULT_TASK))
    colours = ["#4c72b0" if n not in references else "#999999" for n in names]
    labels = [_label(report, n) for n in names]
    left.bar(labels, mae, color=colours)
    left.set_ylabel("mean |category - rating|")
    left.set_title("Category difference (lower is better)")
    right.bar(labels, exact, color=colours)
    right.set_ylabel("exact agreement, %")
    right.set_ylim(0, 100)
    right.set_title("Exact agreement with human ratings")
    for ax, values, fmt in ((left, mae, "{:.2f}"), (right, exact, "{:.0f}")):
        for i, v in enumerate(values):
            ax.text(i, v, fmt.format(v), ha="center", va="bottom", fontsize=8)
        ax.tick_params(axis="x", rotation=30, labelsize=8)
    beside = ", ".join(n for n in names if n in references)
    fig.suptitle(f"{report['outcome']['task']}, {len(report['tools'])} tools: predictors (blue) and the judges "
                 f"beside them (grey: {beside})", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def _nan_to_none(value):
    """NaN (an undefined Spearman) as JSON null, so the report is strict JSON."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_nan_to_none(v) for v in value]
    if isinstance(value, np.generic):
        return _nan_to_none(value.item())
    return value


def write_report(report: Mapping, out_dir: str | Path) -> dict[str, Path]:
    """``report.json``, ``report.md``, ``per_tool.png`` and ``summary.png`` in ``out_dir`` (atomic writes)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "report.json", "md": out_dir / "report.md"}
    with atomic_path(paths["json"]) as tmp:
        Path(tmp).write_text(json.dumps(_nan_to_none(report), indent=1, allow_nan=False) + "\n")
    with atomic_path(paths["md"]) as tmp:
        Path(tmp).write_text(report_markdown(report))
    predictors_and_simulator = [j for j in report["judges"] if j not in BASELINES]
    paths["per_tool_png"] = plot_per_tool(report, out_dir / "per_tool.png", predictors_and_simulator)
    paths["summary_png"] = plot_summary(report, out_dir / "summary.png", report["judges"])
    return paths

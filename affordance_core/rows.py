"""Dataset rows: one variant of a base tool altered, built, simulated and scored, or its failure.

A row holds the variant's design (base, method, requested vector, task),
the realised tool's predictor inputs (``features.feature_row``), its trials'
outcomes and their score (the task's aggregate of them: mode or mean), in the task's unit (hammering: nail depth in m);
columns as ``storage.dataset.DATASET_SCHEMA``. ``base_key`` names the base's
geometry and the task's simulator, so rows of an older base are told apart.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Sequence
from datetime import datetime, timezone

from affordance_core.features import FEATURES_VERSION, SCOOP_VERSION, feature_row
from affordance_core.model import ToolModel
from affordance_core.shells import FACING_IN_COS, INNER_WALL_SHARE
from affordance_core.task import DEFAULT_TASK, get_task, sim_version
from affordance_core.alteration import JOINED_REALISATION, OPEN_REALISATION, apply_vector
from affordance_core.trials import AGGREGATES
from affordance_core.variants import Variant

N_TRIALS = 10
"""Trials per variant; the row's outcome is their score (``TaskSpec.aggregate``: their mode, thesis 4.6, or
lifting's mean)."""


KEYED_FEATURES = {DEFAULT_TASK: ("blow_depth_m", "box_clearance_m"), "scooping_grains": ("scoop_grains",)}
"""Feature columns a task's predictors read that its rows of before them lack (null, read from older files):
its base keys name them and the version of their formulas (:data:`KEYED_VERSIONS`), so rows without them or of
another formula are of an older base version: ``generate`` brings those up to date (:func:`carried_row`) and
simulates only rows of another simulator anew."""
KEYED_VERSIONS = {DEFAULT_TASK: FEATURES_VERSION, "scooping_grains": SCOOP_VERSION}
"""The version of each task's keyed features' formulas (``features.FEATURES_VERSION``, ``SCOOP_VERSION``);
version 0 of a task's keys names none of them, as before its predictors read any."""


def features_version(task: str) -> int:
    """The version of ``task``'s keyed features' formulas (:data:`KEYED_VERSIONS`; 0 for a task with none)."""
    return KEYED_VERSIONS.get(task, 0)


def base_key(model: ToolModel, task: str = DEFAULT_TASK, features_version: int | None = None) -> str:
    """16 hex chars identifying the base tool's geometry and density, the task (hammering's keys name none,
    as before there were others), its simulator version, its ``KEYED_FEATURES`` from version 1 of their
    formulas (and the version after the first: ``features_version``, default the task's, :data:`KEYED_VERSIONS`),
    for a cloud whose normals are a mesh's faces' the inner wall an open part must show
    (``shells.INNER_WALL_SHARE``, ``FACING_IN_COS``) and, for an open action part or one with parts joined to it,
    how its variants are realised (``alteration.OPEN_REALISATION``, ``JOINED_REALISATION``)."""
    named = "" if task == DEFAULT_TASK else f"task={task}|"
    h = hashlib.sha256(f"{model.name}|{model.grasp_label}|{model.action_label}|{model.density_kg_m3!r}|"
                       f"{named}sim={sim_version(task)}".encode())
    version = KEYED_VERSIONS.get(task, 0) if features_version is None else features_version
    if task in KEYED_FEATURES and version > 0:
        h.update(f"features={','.join(KEYED_FEATURES[task])}".encode())
        if version > 1:  # the first version's keys, as they were written, name none
            h.update(f"|features_version={version}".encode())
    for label in sorted(model.parts):
        sq = model.parts[label]
        h.update(repr((label, *sq.parameters().values())).encode())
        h.update(sq.rotation.tobytes() + sq.translation.tobytes())
    h.update(model.cloud.points.tobytes())
    if model.cloud.normals_from_faces and model.cloud.normals is not None:
        # A mesh's parts open only where they show an inner wall (shells.is_open): its scenes and variants are
        # not those of the same points without.
        h.update(f"|inner_wall_share={INNER_WALL_SHARE},facing_in_cos={FACING_IN_COS}".encode())
    if model.cloud.labels is not None:
        h.update(model.cloud.labels.tobytes())
        if model.action_openings is not None:
            h.update(f"open_realisation={OPEN_REALISATION}".encode())
        if model.joined[1][1:]:
            h.update(f"joined_realisation={JOINED_REALISATION}".encode())
    return h.hexdigest()[:16]


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _design(variant: Variant, base_key: str, method_params: str) -> dict:
    return {"variant_id": variant.variant_id, "base": variant.base_name, "base_key": base_key,
            "method": variant.method,
            "parameter": variant.parameter, "method_params": method_params,
            "requested_vector": list(variant.vector), "task": variant.task,
            "sim_version": sim_version(variant.task)}


def variant_row(base: ToolModel, base_key: str, variant: Variant, method_params: str,
                n_trials: int = N_TRIALS) -> dict:
    """Alter the base tool (its key: :func:`base_key`), build the variant's task's scene, run the trials and
    score them: one dataset row."""
    started = time.perf_counter()
    task = get_task(variant.task)
    model = apply_vector(base, variant.vector)
    scene = task.build_scene(model)
    result = task.simulate(model, n_trials, seed=variant.variant_id, scene=scene)
    return {**_design(variant, base_key, method_params), **feature_row(model, variant.task),
            "density_kg_m3": float(model.density_kg_m3),
            "trial_outcomes": [float(d) for d in result.outcomes], "trial_statuses": list(result.statuses),
            "outcome": float(result.score), "category": int(result.category),
            "mjcf_sha256": hashlib.sha256(scene.xml().encode()).hexdigest(),
            "wall_time_s": time.perf_counter() - started, "created_at": _now(), "error": None}


def earlier_base_keys(model: ToolModel, task: str = DEFAULT_TASK) -> set[str]:
    """The keys (:func:`base_key`) the base tool had under the earlier versions of its task's feature formulas
    (:data:`KEYED_VERSIONS`), from version 0, before its predictors read any: its geometry, density, task and
    simulator the same."""
    return {base_key(model, task, version) for version in range(features_version(task))}


def carried_row(base: ToolModel, base_key: str, row: dict, earlier_keys: set[str],
                n_trials: int = N_TRIALS) -> dict | None:
    """A stored row of the base tool (its key now: :func:`base_key`) brought up to date without simulating
    it again, else None.

    Only the feature formulas may differ: the row is a success of one of ``earlier_keys``
    (:func:`earlier_base_keys`: the same geometry, density, task and simulator version, so the same scene and,
    seeded by the variant's id, the same trials) and of the same trial count. Its variant is rebuilt from
    the requested vector, its features worked out anew and its score and category taken again from its
    trials."""
    if row.get("error") is not None or row["base_key"] not in earlier_keys \
            or len(row["trial_outcomes"] or ()) != n_trials:
        return None
    task = get_task(row["task"])
    model = apply_vector(base, row["requested_vector"])
    score = AGGREGATES[task.aggregate](tuple(row["trial_outcomes"]), task.bin_width, n_trials)
    return {**row, "base_key": base_key, **feature_row(model, row["task"]), "density_kg_m3": float(model.density_kg_m3),
            "outcome": float(score), "category": int(task.category(score)), "created_at": _now()}


def carried_rows(base: ToolModel, base_key: str, stored: Sequence[dict], task: str = DEFAULT_TASK,
                 n_trials: int = N_TRIALS) -> list[dict]:
    """The stored rows of the base tool of an earlier version that :func:`carried_row` brings up to date for
    ``task``; those it cannot (or that fail to rebuild) are left out, to be simulated, which records why."""
    earlier = earlier_base_keys(base, task)
    carried = []
    for row in stored:
        try:
            new = carried_row(base, base_key, row, earlier, n_trials)
        except Exception:  # noqa: BLE001 - any row that cannot be rebuilt is simulated instead
            new = None
        if new is not None:
            carried.append(new)
    return carried


def failed_row(variant: Variant, base_key: str, method_params: str, error: str, wall_time_s: float = 0.0) -> dict:
    """The dataset row of a variant that failed: its design and error, results null."""
    return {**_design(variant, base_key, method_params), "wall_time_s": float(wall_time_s), "created_at": _now(),
            "error": error}


def method_params(method: str, *, steps: int | None = None, n: int | None = None, seed: int | None = None) -> str:
    """The design's parameters as the JSON stored with each row."""
    params = {"steps": steps} if method == "sweep" else {"n": n, "seed": seed}
    return json.dumps(params, sort_keys=True)

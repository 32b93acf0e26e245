"""Per-variant simulation tasks: the base tool built once, then per variant alter, build, ten trials, mode.

``simulate_variant`` is cached on its inputs (the variant, the base tool's
key, the trial count) and its own source, retried with delays (but a
``ValueError``, a shape the core can't realise, is final) and timed out;
MuJoCo is stepped in chunks (``affordance_core.sim.run_trial``) so a timeout
stops it. What a task is sent and returns is plain picklable data, so it runs
the same on a thread and on a Dask worker process: the base tool goes as the
bytes of its pickled model (``BaseTool.model_pickle``), results are small
dicts, rows of ``storage.dataset.DATASET_SCHEMA``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import pickle
import time
from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np

from prefect import task
from prefect.cache_policies import INPUTS, NO_CACHE, TASK_SOURCE

from affordance_core import sim
from affordance_core.errors import ToolInputError
from affordance_core.model import ToolModel, x_offset_m
from affordance_core.variants import BASE_POINTS, Variant, apply_vector, base_model

N_TRIALS = 10
VARIANT_TIMEOUT_S = 120.0
"""A variant takes 0.1-0.5 s; one stuck past this is stopped and retried."""
VARIANT_RETRIES = 2
RETRY_DELAYS_S = [1.0, 5.0]


def retryable(task, task_run, state) -> bool:
    """Retry all but a ``ValueError`` (``ToolInputError`` among them): a shape the core refuses or can't
    realise, which the same inputs raise again (the simulation is deterministic)."""
    return not isinstance(state.data, ValueError)


class _ChunkedTimeouts(logging.Filter):
    """Drops Prefect's warning that a worker thread's timeout waits for blocking calls: trials are
    stepped in short chunks of Python, so the timeout's exception lands within a chunk."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Timeout of %s seconds configured for this task, but the task is "
                                              "running in a worker thread")


logging.getLogger("prefect.task_runs").addFilter(_ChunkedTimeouts())


@dataclass(frozen=True, eq=False)
class BaseTool:
    """A positioned base tool and its key: a hash of its parts, cloud, density and the simulator version."""

    model: ToolModel
    key: str

    @property
    def model_pickle(self) -> bytes:
        """The model as the bytes a task is sent. Why not the model, quoted: a ``prefect`` ``quote`` is a
        tuple subclass that comes out of a pickle round trip wrapping a 1-tuple (its ``__new__`` wraps
        again what tuple's ``__getnewargs__`` gives it), so a Dask worker process got ``(model,)``; and
        unquoted, Prefect walks the whole model for futures on every submit. Bytes are neither walked
        nor mangled, and are pickled once per base, not once per task."""
        return pickle.dumps(self.model, protocol=pickle.HIGHEST_PROTOCOL)


def base_key(model: ToolModel) -> str:
    """16 hex chars identifying the base tool's geometry, density and ``sim.SIM_VERSION``."""
    h = hashlib.sha256(f"{model.name}|{model.grasp_label}|{model.action_label}|{model.density_kg_m3!r}|"
                       f"sim={sim.SIM_VERSION}".encode())
    for label in sorted(model.parts):
        sq = model.parts[label]
        h.update(repr((label, sq.a1, sq.a2, sq.a3, sq.e1, sq.e2, sq.kx, sq.ky, sq.bend_k, sq.bend_alpha)).encode())
        h.update(sq.rotation.tobytes() + sq.translation.tobytes())
    h.update(model.cloud.points.tobytes())
    if model.cloud.labels is not None:
        h.update(model.cloud.labels.tobytes())
    return h.hexdigest()[:16]


@task(cache_policy=NO_CACHE, timeout_seconds=600, task_run_name="build-base-{spec}")
def build_base(spec: str, grasp_label: int | None = None, action_label: int | None = None,
               material: str | None = None, n_points: int = BASE_POINTS, mass_kg: float | None = None) -> BaseTool:
    """The base tool by built-in name or tool file (``affordance_core.variants.base_model``).

    A file the core cannot make a tool model of is bad input, reported as ``ToolInputError`` naming it
    (the numerical errors a degenerate cloud can raise included), not as a crash of the run.
    """
    try:
        model = base_model(spec, grasp_label=grasp_label, action_label=action_label, material=material,
                           mass_kg=mass_kg, n_points=n_points)
    except ToolInputError:
        raise
    except (ValueError, IndexError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError) as err:
        raise ToolInputError(spec, f"cannot be made into a tool model ({type(err).__name__}: {err})") from None
    return BaseTool(model, base_key(model))


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _design(variant: Variant, base_key: str, method_params: str) -> dict:
    return {"variant_id": variant.variant_id, "base": variant.base_name, "base_key": base_key,
            "method": variant.method,
            "parameter": variant.parameter, "method_params": method_params,
            "requested_vector": list(variant.vector), "sim_version": sim.SIM_VERSION}


def variant_row(base: ToolModel, base_key: str, variant: Variant, method_params: str,
                n_trials: int = N_TRIALS) -> dict:
    """Alter the base tool (its key: :func:`base_key`), build its scene, run the trials and score them:
    one dataset row."""
    started = time.perf_counter()
    model = apply_vector(base, variant.vector)
    scene = sim.build_scene(model)
    result = sim.simulate_trials(model, n_trials=n_trials, seed=variant.variant_id, scene=scene)
    inertia = [float(v) for v in model.principal_inertia_kg_m2]
    com = [float(v) for v in model.center_of_mass_m]
    return {**_design(variant, base_key, method_params),
            **model.named_vector,
            "inertia_1_kg_m2": inertia[0], "inertia_2_kg_m2": inertia[1], "inertia_3_kg_m2": inertia[2],
            "mass_kg": float(model.mass_kg), "density_kg_m3": float(model.density_kg_m3),
            "com_x_m": com[0], "com_y_m": com[1], "com_z_m": com[2],
            "x_offset_m": x_offset_m(model),
            "trial_depths_m": [float(d) for d in result.depths_m], "trial_statuses": list(result.statuses),
            "mode_depth_m": float(result.mode_m), "category": int(result.category),
            "mjcf_sha256": hashlib.sha256(scene.xml().encode()).hexdigest(),
            "wall_time_s": time.perf_counter() - started, "created_at": _now(), "error": None}


def failed_row(variant: Variant, base_key: str, method_params: str, error: str, wall_time_s: float = 0.0) -> dict:
    """The dataset row of a variant that failed: its design and error, results null."""
    return {**_design(variant, base_key, method_params), "wall_time_s": float(wall_time_s), "created_at": _now(),
            "error": error}


def method_params(method: str, *, steps: int | None = None, n: int | None = None, seed: int | None = None) -> str:
    """The design's parameters as the JSON stored with each row."""
    params = {"steps": steps} if method == "sweep" else {"n": n, "seed": seed}
    return json.dumps(params, sort_keys=True)


@task(cache_policy=(INPUTS - "base_pickle") + TASK_SOURCE, retries=VARIANT_RETRIES, retry_delay_seconds=RETRY_DELAYS_S,
      retry_condition_fn=retryable, timeout_seconds=VARIANT_TIMEOUT_S,
      task_run_name="simulate-{variant.base_name}-{variant.parameter}")
def simulate_variant(base_pickle: bytes, base_key: str, variant: Variant, method_params: str,
                     n_trials: int = N_TRIALS) -> dict:
    """One variant end to end (``variant_row``) of the base tool pickled in ``base_pickle``
    (``BaseTool.model_pickle``); cached on everything but the base, which ``base_key`` stands for."""
    return variant_row(pickle.loads(base_pickle), base_key, variant, method_params, n_trials)

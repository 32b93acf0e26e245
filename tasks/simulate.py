"""Per-variant simulation tasks: the base tool built once, then per variant alter, build, ten trials, score.

``simulate_variant`` is cached on its inputs (the variant, the base tool's
key, the trial count) and its own source, retried with delays (but a
``ValueError``, a shape the core can't realise, is final) and timed out;
MuJoCo is stepped in chunks (``affordance_core.hammering.run_trial``) so a timeout
stops it. What a task is sent and returns is plain picklable data, so it runs
the same on a thread and on a Dask worker process: the base tool goes as the
bytes of its pickled model (``BaseTool.model_pickle``), results are small
dicts, rows of ``storage.dataset.DATASET_SCHEMA``.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import numpy as np

from prefect import task
from prefect.cache_policies import INPUTS, NO_CACHE, TASK_SOURCE

from affordance_core import rows
from affordance_core.assembly import BASE_POINTS, base_model
from affordance_core.errors import ToolInputError
from affordance_core.model import ToolModel
from affordance_core.rows import N_TRIALS
from affordance_core.task import DEFAULT_TASK
from affordance_core.variants import Variant

VARIANT_TIMEOUT_S = 120.0
"""A hammering variant takes 0.1-0.5 s; one stuck past this is stopped and retried."""
SLOW_TASK_VARIANT_TIMEOUT_S = 600.0
"""The same for a variant of lifting or scooping, 15-60 s (ten trials of 1.5-6 s)."""
VARIANT_RETRIES = 2
RETRY_DELAYS_S = [1.0, 5.0]


def retryable(task, task_run, state) -> bool:
    """Retry all but a ``ValueError`` (``ToolInputError`` among them): a shape the core refuses or can't
    realise, which the same inputs raise again (the simulation is deterministic)."""
    return not isinstance(state.data, ValueError)


@dataclass(frozen=True, eq=False)
class BaseTool:
    """A positioned base tool and its key (``rows.base_key``: its parts, cloud, density, task, simulator
    version)."""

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


@task(cache_policy=NO_CACHE, timeout_seconds=600, task_run_name="build-base-{spec}")
def build_base(spec: str, grasp_label: int | None = None, action_label: int | None = None,
               material: str | None = None, n_points: int = BASE_POINTS, mass_kg: float | None = None,
               task_name: str = DEFAULT_TASK) -> BaseTool:
    """The base tool by built-in name or tool file (``affordance_core.assembly.base_model``), keyed for
    ``task_name``.

    A file the core cannot make a tool model of is bad input, reported as ``ToolInputError`` naming it
    (the numerical errors a degenerate cloud can raise included), not as a crash of the run.
    """
    try:
        model = base_model(spec, grasp_label=grasp_label, action_label=action_label, material=material,
                           mass_kg=mass_kg, n_points=n_points, task=task_name)
    except ToolInputError:
        raise
    except (ValueError, IndexError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError) as err:
        raise ToolInputError(spec, f"cannot be made into a tool model ({type(err).__name__}: {err})") from None
    return BaseTool(model, rows.base_key(model, task_name))


@task(cache_policy=(INPUTS - "base_pickle") + TASK_SOURCE, retries=VARIANT_RETRIES, retry_delay_seconds=RETRY_DELAYS_S,
      retry_condition_fn=retryable, timeout_seconds=VARIANT_TIMEOUT_S,
      task_run_name="simulate-{variant.base_name}-{variant.parameter}")
def simulate_variant(base_pickle: bytes, base_key: str, variant: Variant, method_params: str,
                     n_trials: int = N_TRIALS) -> dict:
    """One variant end to end (``rows.variant_row``) of the base tool pickled in ``base_pickle``
    (``BaseTool.model_pickle``); cached on everything but the base, which ``base_key`` stands for."""
    return rows.variant_row(pickle.loads(base_pickle), base_key, variant, method_params, n_trials)


@task(cache_policy=NO_CACHE, task_run_name="carry-over-{base_name}")
def carry_over(base_pickle: bytes, base_key: str, base_name: str, stored: list[dict], task_name: str = DEFAULT_TASK,
               n_trials: int = N_TRIALS) -> list[dict]:
    """``base_name``'s stored rows of an earlier version brought up to this one for ``task_name`` without
    simulating them again (``rows.carried_rows``)."""
    return rows.carried_rows(pickle.loads(base_pickle), base_key, stored, task_name, n_trials)

"""The environment the factory runs in, set in one place: ``configure()``, called by the CLI and the flows.

Every value is a default: one already in the environment wins. Call it before
MuJoCo or a Prefect server starts; calling it again changes nothing.
"""

from __future__ import annotations

import logging
import os


class _ChunkedTimeouts(logging.Filter):
    """Drops Prefect's warning that a worker thread's timeout waits for blocking calls: trials are
    stepped in short chunks of Python (``hammering.run_trial``), so the timeout's exception lands within a chunk."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Timeout of %s seconds configured for this task, but the task is "
                                              "running in a worker thread")


_TIMEOUT_FILTER = _ChunkedTimeouts()


def configure(*, quiet: bool = False) -> None:
    """Set the factory's environment defaults.

    - ``MUJOCO_GL=egl``: MuJoCo picks its OpenGL backend at import; EGL renders
      headless with Mesa, no GPU.
    - An ephemeral Prefect server (one this process starts) records each
      task-run state event in its own transaction by default, ~40 ms of its CPU
      per variant, taken from the trials; in batches of 100 they reach its
      database up to the flush interval (5 s) later, and nothing reads them
      sooner. A server started elsewhere keeps its own settings.
    - Prefect's warning about timeouts in worker threads is dropped (see
      ``_ChunkedTimeouts``).

    quiet (the CLI): no telemetry from an offline machine, an ephemeral
    server's shutdown noise at CRITICAL, task runs logged from WARNING (one
    line per task run would bury a flow's progress lines). Set before Prefect
    configures its logging.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE", "100")
    task_runs = logging.getLogger("prefect.task_runs")
    if _TIMEOUT_FILTER not in task_runs.filters:
        task_runs.addFilter(_TIMEOUT_FILTER)
    if quiet:
        os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
        if not os.environ.get("PREFECT_API_URL"):
            os.environ.setdefault("PREFECT_SERVER_LOGGING_LEVEL", "CRITICAL")
        os.environ.setdefault("PREFECT_LOGGING_LOGGERS_PREFECT_TASK_RUNS_LEVEL", "WARNING")

"""The Prefect API a command runs its flows against: the configured server, else an ephemeral one it owns.

Prefect starts its own ephemeral server in the caller's process group, so
Ctrl-C or a SIGTERM to the group kills the server first and the flow then
spends minutes retrying to report its crash to it. The server started here
runs in its own session, out of reach of signals to the command's group, and
dies with the command (``PR_SET_PDEATHSIG``, so even a kill -9 leaves no
server behind); ``ephemeral_api`` stops it when the block ends, after the
flow has recorded its final state.
"""

from __future__ import annotations

import ctypes
import inspect
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal the kernel sends a process when its parent dies (Linux)."""
STARTUP_TIMEOUT_S = 120
"""An ephemeral server takes 5-15 s to start on the project machine; more on a loaded one."""


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the server is still stopped at exit (atexit)
        pass


def _own_session_server(port: int):
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import get_current_settings

    class OwnSessionServer(SubprocessASGIServer):
        """Prefect's ephemeral server, started in its own session and tied to this process's life."""

        def _run_uvicorn_command(self) -> subprocess.Popen:
            import prefect

            # as SubprocessASGIServer starts it, in a session of its own
            env = {**os.environ, "PREFECT_UI_ENABLED": "0", "PREFECT__SERVER_EPHEMERAL": "1",
                   "PREFECT__SERVER_FINAL": "1",
                   **get_current_settings().to_environment_variables(exclude_unset=True)}
            return subprocess.Popen(
                [sys.executable, "-m", "uvicorn", "--app-dir", str(prefect.__module_path__.parent), "--factory",
                 "prefect.server.api.server:create_app", "--host", "127.0.0.1", "--port", str(self.port),
                 "--log-level", "error", "--lifespan", "on"],
                env=env, start_new_session=True, preexec_fn=_die_with_parent)

    return OwnSessionServer(port)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def prefect_api() -> Iterator[str]:
    """The configured ``PREFECT_API_URL``; without one, an ephemeral server of this process's own for the
    block (its URL set for the block, and so for Dask workers on this machine, which get the flow's
    settings)."""
    from prefect.context import _temporary_global_settings_context, get_settings_context
    from prefect.settings import PREFECT_API_URL, PREFECT_UI_URL, temporary_settings

    configured = PREFECT_API_URL.value()
    if configured:
        yield configured
        return
    server = _own_session_server(_free_port())
    try:
        server.start(timeout=STARTUP_TIMEOUT_S)
        # as prefect_test_harness does: the URL for this thread and every thread the flow starts; no UI link
        # (the ephemeral server serves none)
        with temporary_settings({PREFECT_API_URL: server.api_url, PREFECT_UI_URL: ""}), \
                _temporary_global_settings_context(get_settings_context()):
            try:
                yield server.api_url
            finally:
                _drain()  # the run's last logs and events reach the server before it stops
    finally:
        server.stop()


def _drain() -> None:
    from prefect.events.worker import EventsWorker
    from prefect.logging.handlers import APILogWorker
    from prefect.utilities.asyncutils import run_coro_as_sync

    async def drain() -> None:
        try:
            result = APILogWorker.instance().drain()
            if inspect.isawaitable(result):
                await result
        except RuntimeError:  # no log worker was started
            pass
        result = EventsWorker.drain_all()
        if inspect.isawaitable(result):
            await result

    run_coro_as_sync(drain())

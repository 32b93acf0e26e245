"""Flow tests run against a real Prefect server: a session-scoped ``prefect_test_harness``.

Prefect's home (its database, settings and the task cache) is a temporary
folder, set before Prefect is imported, so nothing is written to the user's home.
"""

import os
import tempfile

PREFECT_HOME = tempfile.mkdtemp(prefix="prefect-home-")
os.environ["PREFECT_HOME"] = PREFECT_HOME
os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def prefect_server():
    """The harness's API URL; the ephemeral server takes 12-15 s to start on the project machine."""
    from prefect.settings import PREFECT_API_URL
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield PREFECT_API_URL.value()

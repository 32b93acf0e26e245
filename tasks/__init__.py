"""Prefect tasks: thin ``@task`` wrappers over :mod:`affordance_core` (caching, retries, timeouts)."""

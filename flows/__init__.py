"""Prefect flows: compose :mod:`tasks`; the CLI's and the deployments' entry points."""

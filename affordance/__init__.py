"""The ``affordance`` command-line entry point (see :mod:`affordance.cli`)."""

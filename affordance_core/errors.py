"""Errors raised on bad user input."""

from __future__ import annotations

from os import PathLike


class ToolInputError(ValueError):
    """Bad tool input: a missing or malformed file, an empty cloud, non-finite data.

    ``str(err)`` is one line, ``"<source>: <problem>"``, fit to print as it is.
    """

    def __init__(self, source: str | PathLike[str] | None, problem: str):
        self.source = None if source is None else str(source)
        self.problem = " ".join(problem.split())
        super().__init__(self.problem if self.source is None else f"{self.source}: {self.problem}")

    def __reduce__(self):
        # why: an exception unpickles as cls(*args), and args holds the joined message only; a Dask worker
        # process sends its task's errors back pickled
        return type(self), (self.source, self.problem)


class ToolDataWarning(UserWarning):
    """Tool data that is usable but not as given (e.g. degenerate normals that are dropped)."""

"""The ``affordance`` command line: one entry point, one subcommand per job.

Bad input prints one line, ``error: <file>: <problem>``, and exits with 2. A
command that ran but did not do all of its job (variants or tools that failed)
says so in one line and exits with 1. Ctrl-C exits with 130, SIGTERM with 143.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
import warnings

import click

from affordance_core.errors import ToolInputError
from flows.configure import configure


class _Cli(click.Group):
    """A click group that turns user errors into one line and exit status 2."""

    def main(self, *args, **kwargs):
        kwargs["standalone_mode"] = False
        warnings.showwarning = _one_line_warning
        try:
            return super().main(*args, **kwargs)
        except ToolInputError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)
        except Failed as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(1)
        except Interrupted as err:
            click.echo(f"interrupted ({err}): what was written is kept; the same command again completes it",
                       err=True)
            sys.exit(128 + err.signum)
        except click.exceptions.Exit as err:
            sys.exit(err.exit_code)
        except click.ClickException as err:
            err.show()
            sys.exit(2 if isinstance(err, click.UsageError) else err.exit_code)
        except click.exceptions.Abort as err:
            if isinstance(err.__context__, KeyboardInterrupt):  # click turns Ctrl-C into Abort
                click.echo("interrupted", err=True)
                sys.exit(128 + signal.SIGINT)
            click.echo("aborted", err=True)
            sys.exit(1)
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            click.echo(f"error: {where}{err.strerror or err}", err=True)
            sys.exit(2)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {message}", err=True)


@click.group(cls=_Cli, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="affordance-factory")
def cli() -> None:
    """Affordance Factory: how well can a tool hammer a nail, from its 3D shape."""
    configure(quiet=True)


class _InputErrorRecords(logging.Filter):
    """Drops Prefect's records of a run that failed on bad input (``ToolInputError``): their tracebacks
    would bury the one line the command prints for it. Any other failure keeps its traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], ToolInputError):
            return False
        return "ToolInputError" not in record.getMessage()


class Failed(Exception):
    """The command ran, but did not do all of its job: one line, exit status 1."""


def run_flow(flow, *args, **kwargs):
    """Run a Prefect flow as a command does: against the configured server, else an ephemeral one of its own
    (in its own session, stopped at the end: a signal to the command's process group cannot kill it first).
    Ctrl-C and SIGTERM interrupt the flow, which keeps what it wrote; the command exits 130 or 143."""
    from prefect.exceptions import TerminationSignal

    from flows.server import prefect_api

    for name in ("prefect.flow_runs", "prefect.task_runs"):
        logging.getLogger(name).addFilter(_InputErrorRecords())
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        # why SIGINT too: a shell starts a background job with SIGINT ignored, and Python keeps it so
        handlers = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
                    signal.SIGTERM: signal.signal(signal.SIGTERM, _terminate)}
    try:
        with prefect_api():
            return flow(*args, **kwargs)
    except TerminationSignal as err:
        raise Interrupted(err.signal) from None
    except KeyboardInterrupt:
        raise Interrupted(signal.SIGINT) from None
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)


class Interrupted(Exception):
    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _terminate(signum, frame) -> None:
    from prefect.exceptions import TerminationSignal

    raise TerminationSignal(signum)


def main() -> None:
    cli()

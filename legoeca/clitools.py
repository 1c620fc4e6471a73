"""What both CLIs (`legoeca`, `legoeca-bench`) share: user mistakes become one line and exit 2."""

from __future__ import annotations

import functools
import sys

import click

from .errors import UserError
from .executors import EXECUTORS

# Shared ranges of the numeric options of both CLIs: refused while click parses, before work.
MAX_SEED = 2**63 - 1  # seeds are stored as int64 wherever they are written
MAX_MANUALS = 10**6  # far beyond the paper's 1429; a typo like 1e30 must not start a run
MAX_WORKERS = 1024
SEED = click.IntRange(0, MAX_SEED)
MANUALS = click.IntRange(1, MAX_MANUALS)
WORKERS = click.IntRange(1, MAX_WORKERS)


def executor_options(what: str):
    """`--executor` and `--scheduler`, the same for both CLIs (legoeca.executors): `what` names
    the unit of work in the help text (shards, manuals)."""

    def decorate(fn):
        fn = click.option(
            "--scheduler",
            default=None,
            help="--executor dask: the scheduler, tcp://HOST:PORT or a scheduler JSON file.",
        )(fn)
        return click.option(
            "--executor",
            type=click.Choice(list(EXECUTORS)),
            default="local",
            show_default=True,
            help=f"Where {what} run: local processes, a Dask cluster, a Dask LocalCluster, or "
            "--workers Dask workers submitted as SLURM jobs (docs/guide/cluster.md).",
        )(fn)

    return decorate


def user_errors(fn):
    """Turn a UserError (or a bad file) into one line `Error: …` on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (UserError, OSError) as exc:
            click.echo(f"Error: {exc}", err=True)
            sys.exit(2)

    return wrapper


class OneLineErrors(click.Group):
    """A click group whose usage errors are one line `Error: …` (exit 2), like user errors."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except click.exceptions.Abort:
            click.echo("Aborted!", err=True)
            sys.exit(1)
        except click.ClickException as exc:
            click.echo(f"Error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        sys.exit(code if isinstance(code, int) else 0)

"""What both CLIs (`legoeca`, `legoeca-bench`) share: user mistakes become one line and exit 2."""

from __future__ import annotations

import functools
import sys

import click

from .errors import UserError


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

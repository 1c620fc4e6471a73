"""Errors a user can cause: the CLI prints their one-line message and exits non-zero."""

__all__ = ["UserError"]


class UserError(Exception):
    """A mistake in the user's input: a bad option, file, field or value, named in the message."""

"""Errors raised by the benchmark for bad inputs (files, columns, values)."""

from legoeca.errors import UserError

__all__ = ["BenchError"]


class BenchError(UserError):
    """A benchmark input is unusable; the one-line message names the file and what is wrong."""

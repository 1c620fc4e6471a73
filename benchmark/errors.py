"""Errors raised by the benchmark for bad inputs (files, columns, values)."""


class BenchError(Exception):
    """A benchmark input is unusable; the one-line message names the file and what is wrong."""

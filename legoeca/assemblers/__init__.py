"""Assemblers: the interface, the built-in training-free assembler, and the lifter.

This package's ``__all__`` is the public API (docs/reference/public-api.md): the ``Assembler``
protocol and its input, the default assembler, and ``connection_candidates``, MEPNet-style
lifting (the poses that mate a part with a shape's free connection points), which learned
models use for their candidate poses.
"""

from .base import Assembler, StepInput, StepPart
from .default import DefaultAssembler, DefaultAssemblerConfig
from .lifting import connection_candidates

__all__ = [
    "Assembler",
    "DefaultAssembler",
    "DefaultAssemblerConfig",
    "StepInput",
    "StepPart",
    "connection_candidates",
]

"""Assemblers: the interface and the built-in training-free assembler."""

from .base import Assembler, StepInput, StepPart

__all__ = ["Assembler", "StepInput", "StepPart"]

"""Assemblers: the interface and the built-in training-free assembler."""

from .base import Assembler, StepInput, StepPart
from .default import DefaultAssembler, DefaultAssemblerConfig

__all__ = ["Assembler", "DefaultAssembler", "DefaultAssemblerConfig", "StepInput", "StepPart"]

"""The assembler interface (MEPNet's role): a noisy manual image in, one pose per part out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..assembly import Assembly, Pose
from ..camera import Camera


@dataclass(frozen=True)
class StepPart:
    """A part the step adds, as a real manual's parts list prints it: type and colour."""

    part_id: str
    color: int


@dataclass(frozen=True)
class StepInput:
    """All an assembler may see for step k: nothing of the step's ground-truth poses.

    `image` is the (noisy) manual image of step k, showing the model after the step;
    `shape` is the shape before step k (ground truth while generating, the predicted
    history in the setwise benchmark); `parts` lists the step's parts (counts included).
    """

    image: np.ndarray
    shape: Assembly
    parts: tuple[StepPart, ...]
    camera: Camera


@runtime_checkable
class Assembler(Protocol):
    """Places a step's parts: returns one pose per entry of `step.parts`, in that order."""

    name: str

    def assemble(self, step: StepInput) -> list[Pose]: ...

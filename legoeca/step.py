"""One step of a manual, written once for generation and the benchmark (docs/ARCHITECTURE.md).

:func:`assemble` calls the assembler on a private copy of the shape and checks its answer
(:class:`AnswerError` names the assembler and what was wrong). :class:`Prediction` is one
answer and what derives from it, each computed only when asked: the predicted placements,
the erroneous render (the shape plus the predicted parts), the part images and the shape
after the step. :func:`lattice_problem` is the one check that a pose is on the lattice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .assemblers.base import StepInput, StepPart
from .assembly import Assembly, Placement, Pose
from .camera import Camera
from .errors import UserError
from .plugins import name_of
from .tools import Tools


class AnswerError(UserError):
    """An assembler answered something other than one lattice Pose per listed part."""


def pose_problem(pose: Any) -> str | None:
    """What keeps ``pose`` off the lattice (None if nothing): a real :class:`Pose` whose fields
    pass :func:`lattice_problem`."""
    if type(pose) is not Pose:
        return f"{pose!r} is not a Pose"
    return lattice_problem(pose.x, pose.y, pose.z, pose.yaw)


def lattice_problem(x: Any, y: Any, z: Any, yaw: Any) -> str | None:
    """The one check of a pose's fields: x and z finite float multiples of 0.5 stud, y a whole
    number of plates (an int) and yaw an int 0-3 (what ``Pose`` would make of them, unfolded)."""
    for axis, v in (("x", x), ("z", z)):
        if type(v) is not float or not math.isfinite(v) or (2 * v) % 1:
            return f"{axis} {v!r} is not a multiple of 0.5 stud"
    if type(y) is not int:
        return f"y {y!r} is not a whole number of plates"
    if type(yaw) is not int or not 0 <= yaw <= 3:
        return f"yaw {yaw!r} is not an int 0-3"
    return None


def assemble(
    tools: Tools, image: np.ndarray, shape: Assembly, parts: tuple[StepPart, ...], camera: Camera
) -> tuple[Pose, ...]:
    """The assembler's poses for a step, computed on a private copy of ``shape`` and checked:
    one lattice Pose per listed part, in order (AnswerError otherwise)."""
    answer = tools.assembler.assemble(StepInput(image, shape.copy(), parts, camera))
    who = f"assembler {name_of(tools.assembler)!r}"
    try:
        poses = tuple(answer)
    except TypeError:
        raise AnswerError(f"{who} returned {type(answer).__name__}, not a list of Pose") from None
    if len(poses) != len(parts):
        raise AnswerError(f"{who} returned {len(poses)} poses for {len(parts)} parts")
    for i, pose in enumerate(poses):
        problem = pose_problem(pose)
        if problem:
            raise AnswerError(f"{who}: pose of part {i} ({parts[i].part_id}): {problem}")
    return poses


@dataclass(frozen=True)
class Prediction:
    """One answer to a step on the shape before it; what derives from it is made on demand."""

    tools: Tools
    camera: Camera
    shape: Assembly  # the shape before the step; never modified
    parts: tuple[StepPart, ...]
    poses: tuple[Pose, ...]

    @cached_property
    def placements(self) -> list[Placement]:
        """The step's parts at the predicted poses."""
        return [
            Placement(p.part_id, pose, p.color)
            for p, pose in zip(self.parts, self.poses, strict=True)
        ]

    def render(self) -> np.ndarray:
        """The erroneous render: the shape before plus the predicted parts (colour only)."""
        from .scene import scene_items

        items = scene_items(self.shape.placements + self.placements, self.tools.catalog)
        return self.tools.renderer.render(items, self.camera, masks=False, depth=False).color

    def part_images(self, crop: int | None = None) -> tuple[np.ndarray, ...]:
        """Each predicted part rendered alone (white background): the full frame, or a tight
        square resized to ``crop`` pixels."""
        from .scene import scene_items

        return tuple(
            self.tools.renderer.render_part(item, self.camera, crop=crop).color
            for item in scene_items(self.placements, self.tools.catalog)
        )

    @cached_property
    def shape_after(self) -> Assembly:
        """The shape before plus the predicted parts, added unchecked (what was said is what
        the shape becomes)."""
        after = self.shape.copy()
        for p in self.placements:
            after.add(p, check=False)
        return after


def listed_parts(truth: list[Placement]) -> tuple[StepPart, ...]:
    """The step's parts list as a manual prints it: type and colour, no pose."""
    return tuple(StepPart(p.part_id, p.color) for p in truth)

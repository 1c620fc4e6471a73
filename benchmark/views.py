"""What a corrector sees of one step (docs/reference/writing-a-corrector.md, "What a corrector
sees").

Everything in a :class:`StepView` is built here from the assembler's
:class:`legoeca.step.Prediction` on the *predicted* history, as fresh copies (a corrector
that writes into its view changes nothing the harness keeps). The manual is named by an
opaque id, fresh per manual per run and never written to the outputs.
"""

from __future__ import annotations

import secrets

import numpy as np

from benchmark.correctors.base import StepView, ViewPart
from legoeca.assembly import Pose
from legoeca.camera import Camera
from legoeca.step import Prediction


def opaque_manual_id() -> str:
    """A fresh random id for one manual in one run: it says nothing about the manual."""
    return secrets.token_hex(8)


def step_view(
    manual: str,
    step: int,
    image: np.ndarray,
    camera: Camera,
    shown: Prediction,
    seed: int,
    needs: frozenset[str],
) -> StepView:
    """The corrector's view of a step; the optional inputs are computed only if it ``needs``
    them (the erroneous render, the part images, the occupancy before and after)."""
    assembly_image = shown.render() if "assembly_image" in needs else None
    part_images = shown.part_images() if "part_images" in needs else None
    voxels = None
    if "voxels" in needs:
        voxels = (shown.shape.occupancy(), shown.shape_after.occupancy())
    parts = tuple(
        ViewPart(p.part_id, p.color, Pose(pose.x, pose.y, pose.z, pose.yaw))
        for p, pose in zip(shown.parts, shown.poses, strict=True)
    )
    return StepView(
        manual,
        step,
        image.copy(),
        camera,
        shown.shape.copy(),
        parts,
        seed,
        assembly_image,
        part_images,
        voxels,
    )

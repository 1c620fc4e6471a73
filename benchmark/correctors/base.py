"""The corrector interface: what a corrector may see of one step, and what it must return.

A corrector is shown one step of the setwise benchmark (:class:`StepView`) and returns, for
each part the step adds and in the order of ``view.parts``, a :data:`Decision`: a status (one
of ``correct``, ``position``, ``rotation``, ``both``) and the :class:`Pose` it wants the part
to have. There is no ``None``: every part gets a pose, on the lattice and inside the 130³
grid (docs/reference/writing-a-corrector.md, "Answers"); the harness refuses any other answer with
an error naming the corrector and the field. Nothing in a :class:`StepView` is ground truth except
the manual image itself (which *is* the manual). The one exception is the ``oracle`` sanity
bound: a corrector that sets ``wants_ground_truth = True`` is called through
``correct_with_truth(view, truth)`` instead of ``correct(view)``, and the run is marked as
using ground truth in its report.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from legoeca.assembly import Assembly, Pose
from legoeca.camera import Camera
from legoeca.plugins import PluginEnv

__all__ = [
    "OPTIONAL_INPUTS",
    "Corrector",
    "CorrectorEnv",
    "Decision",
    "StepTruth",
    "StepView",
    "ViewPart",
    "uses_ground_truth",
]

#: The optional inputs a corrector may ask for in ``needs``.
OPTIONAL_INPUTS: frozenset[str] = frozenset({"assembly_image", "part_images", "voxels"})

#: What a corrector returns per part: (status, pose); the pose is always a lattice Pose.
Decision = tuple[str, Pose]


@dataclass(frozen=True)
class ViewPart:
    """One part the step adds: its type and colour (the manual's parts list) and the pose the
    assembler gave it (always a lattice Pose: an assembler answers one per part)."""

    part_id: str
    color: int
    pose: Pose


@dataclass(frozen=True)
class StepView:
    """All a corrector may see of step ``step`` of a manual: no ground-truth pose anywhere.

    ``manual`` is an opaque id, fresh per manual per run (the same for all steps of a manual
    in one run, unrelated to the manual's seed, never written to the outputs).
    ``manual_image`` is the manual's image of the step (the model after the step), clean by
    default or the assembler's noisy copy with ``--corrector-view noisy``. ``shape`` is the
    *predicted* shape before the step (a private copy). ``parts`` lists the step's parts with
    the assembler's poses. ``seed`` seeds any randomness of the corrector (derived from the
    run seed, the manual and the step, so results do not depend on the worker count, and
    useless for finding the manual without the run seed).
    The optional fields are filled only when the corrector lists them in ``needs``:
    ``assembly_image`` the render of ``shape`` plus the parts at the assembler's poses;
    ``part_images`` each part rendered alone at its assembler pose (full frame, white
    background); ``voxels`` the 130³ occupancy grids before and after the assembler's step.
    """

    manual: str
    step: int
    manual_image: np.ndarray
    camera: Camera
    shape: Assembly
    parts: tuple[ViewPart, ...]
    seed: int
    assembly_image: np.ndarray | None = None
    part_images: tuple[np.ndarray, ...] | None = None
    voxels: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class StepTruth:
    """Ground truth of a step, given ONLY to correctors with ``wants_ground_truth = True``.

    ``poses[i]`` is the ground-truth pose matched to part ``i`` (identical parts are
    interchangeable; the harness matches them exactly as it scores them), ``statuses[i]`` the
    true status of the assembler's pose of part ``i``.
    """

    poses: tuple[Pose, ...]
    statuses: tuple[str, ...]


#: What a corrector factory is called with (:mod:`legoeca.plugins`, one convention for
#: assemblers and correctors): a renderer of its own, the same size as the manual images
#: (never the one that drew the ground truth), the part catalog and the image size.
CorrectorEnv = PluginEnv


@runtime_checkable
class Corrector(Protocol):
    """Checks and corrects the parts of one step: one (status, pose) per ``view.parts`` entry."""

    name: str
    needs: frozenset[str]

    def correct(self, view: StepView) -> list[Decision]: ...


def uses_ground_truth(corrector: object) -> bool:
    """Whether the harness must call ``correct_with_truth`` (the documented oracle channel)."""
    return bool(getattr(corrector, "wants_ground_truth", False))

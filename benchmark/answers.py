"""Checking a corrector's answer before the harness uses it (docs/BENCHMARK.md, "Answers").

An answer is one ``(status, Pose)`` per part of the step, in the order of ``view.parts``: a
status in :data:`legoeca.assembly.STATUSES` and a Pose on the lattice (x and z multiples of
0.5 stud, y whole plates, yaw an int 0-3) whose part stays inside the 130³ grid. Anything
else is refused with a one-line :class:`BenchError` naming the corrector and the field.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmark.errors import BenchError
from legoeca.assembly import GRID_SHAPE, STATUSES, Assembly, Pose
from legoeca.step import pose_problem


def check_answer(
    answer: Any, shape: Assembly, parts: tuple, who: str
) -> tuple[tuple[str, ...], tuple[Pose, ...]]:
    """The statuses and poses of a valid answer for ``parts`` (``listed_parts`` of the step)
    on the harness's own predicted ``shape``; BenchError naming ``who`` and the field."""
    name = f"corrector {who!r}"
    try:
        decisions = list(answer)
    except TypeError:
        raise BenchError(
            f"{name} returned {type(answer).__name__}, not a list of (status, pose) decisions"
        ) from None
    if len(decisions) != len(parts):
        raise BenchError(
            f"{name} returned {len(decisions)} decisions for {len(parts)} parts "
            "(one per part, in the order of view.parts)"
        )
    statuses, poses = [], []
    for i, (decision, part) in enumerate(zip(decisions, parts, strict=True)):
        where = f"{name}: decision {i} ({part.part_id})"
        if not isinstance(decision, tuple | list) or len(decision) != 2:
            raise BenchError(f"{where}: {decision!r} is not a (status, pose) pair")
        status, pose = decision
        if type(status) is not str or status not in STATUSES:
            raise BenchError(f"{where}: status {status!r} is not one of {', '.join(STATUSES)}")
        problem = pose_problem(pose)
        if problem:
            raise BenchError(f"{where}: pose: {problem}")
        vox = shape.part_voxels(shape.catalog[part.part_id], pose)
        if np.any(vox < 0) or np.any(vox >= np.asarray(GRID_SHAPE)):
            raise BenchError(f"{where}: pose {pose}: the part would leave the 130³ grid")
        statuses.append(status)
        poses.append(pose)
    return tuple(statuses), tuple(poses)

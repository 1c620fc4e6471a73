"""The correction policy (the paper's; docs/SCANET.md): from head outputs to (status, pose).

A part predicted `correct` keeps the assembler's pose; `position` replaces its position,
`rotation` its yaw, `both` both. Positions come from the per-axis argmax (y over whole-plate
bins only), so they are lattice poses; a predicted yaw equivalent to the assembler's under the
part's symmetry keeps the assembler's, any other folds to its class representative. With
`threshold` set, a part is called wrong only when P(not correct) >= threshold (off by
default: the argmax status, as in the paper).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from legoeca.assembly import STATUSES, Pose
from legoeca.parts.catalog import Part

from .lattice import ORIGIN, bins_pose, fold_yaw


@dataclass(frozen=True)
class PartHeads:
    """One part's head outputs as probabilities (or any scores that argmax the same way):
    `status` (4,), `rotation` (4,), `x`, `y`, `z` (130,) each."""

    status: np.ndarray
    rotation: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


def decide_status(status: np.ndarray, threshold: float | None = None) -> str:
    """The argmax status; with a threshold, `correct` unless P(not correct) >= threshold
    (then the most likely wrong status). `status` must be probabilities for a threshold."""
    if threshold is None:
        return STATUSES[int(np.argmax(status))]
    if 1.0 - float(status[0]) < threshold:
        return "correct"
    return STATUSES[1 + int(np.argmax(status[1:]))]


def best_position(heads: PartHeads) -> tuple[int, int, int]:
    """Per-axis argmax bins; y only over whole-plate bins (same parity as the origin's)."""
    y = np.full_like(np.asarray(heads.y, float), -np.inf)
    even = slice(ORIGIN[1] % 2, None, 2)
    y[even] = np.asarray(heads.y, float)[even]
    return int(np.argmax(heads.x)), int(np.argmax(y)), int(np.argmax(heads.z))


def correct_part(
    part: Part, current: Pose, heads: PartHeads, threshold: float | None = None
) -> tuple[str, Pose]:
    """The (status, pose) the policy gives one part whose assembler pose is `current`."""
    status = decide_status(heads.status, threshold)
    if status == "correct":
        return status, current
    yaw = int(np.argmax(heads.rotation))
    if status in ("rotation", "both") and not part.yaws_equivalent(yaw, current.yaw):
        yaw = fold_yaw(part, yaw)
    else:
        yaw = current.yaw
    if status in ("position", "both"):
        bx, by, bz = best_position(heads)
        return status, bins_pose(bx, by, bz, yaw)
    return status, Pose(current.x, current.y, current.z, yaw)


def correct_parts(
    parts: Sequence[Part],
    current: Sequence[Pose],
    heads: Sequence[PartHeads],
    threshold: float | None = None,
) -> list[tuple[str, Pose]]:
    """The policy applied to every part of a step."""
    return [correct_part(p, c, h, threshold) for p, c, h in zip(parts, current, heads, strict=True)]

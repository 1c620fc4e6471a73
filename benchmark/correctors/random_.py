"""The ``random`` corrector: a seeded coin per part, the chance-level baseline.

Each part is called correct with probability 1/2 and kept; otherwise it gets a random error
status and its pose is perturbed accordingly (a shift of 1-2 studs in x or z for a position
error, another yaw for a rotation error). The draws come from ``view.seed`` only.
"""

from __future__ import annotations

import numpy as np

from legoeca.assembly import Pose

from .base import CorrectorEnv, Decision, StepView


class RandomCorrector:
    """Flags about half of the parts as wrong, at random, and moves those."""

    name = "random"
    needs: frozenset[str] = frozenset()

    def __init__(self, env: CorrectorEnv | None = None, p_keep: float = 0.5) -> None:
        del env
        self.p_keep = p_keep

    def correct(self, view: StepView) -> list[Decision]:
        rng = np.random.default_rng(view.seed)
        out: list[Decision] = []
        for part in view.parts:
            if rng.random() < self.p_keep:
                out.append(("correct", part.pose))
                continue
            status = ("position", "rotation", "both")[int(rng.integers(3))]
            out.append((status, _perturb(part.pose, status, rng)))
        return out


def _perturb(pose: Pose, status: str, rng: np.random.Generator) -> Pose:
    """The pose moved (position), turned (rotation) or both, by a random lattice step."""
    x, z, yaw = pose.x, pose.z, pose.yaw
    if status in ("position", "both"):
        step = float(rng.choice([-2.0, -1.0, 1.0, 2.0]))
        if rng.random() < 0.5:
            x += step
        else:
            z += step
    if status in ("rotation", "both"):
        yaw += int(rng.integers(1, 4))
    return Pose(x, pose.y, z, yaw)

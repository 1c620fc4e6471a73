"""Poses as SCANet's classes: position bins per axis, folded yaws, the normalised 6-D pose.

Bins are the 130 occupancy cells per axis (docs/models/scanet.md): x and z in half studs from cell
65, y in half plates from cell 16, so a lattice pose has x/z bins `2x + 65`, `2z + 65` and an
even-offset y bin `2y + 16`. Yaws fold to the smallest yaw of their symmetry class.
"""

from __future__ import annotations

from legoeca.assembly import GRID_ORIGIN, Pose
from legoeca.parts import Part

from .config import GRID

ORIGIN = tuple(int(v) for v in GRID_ORIGIN)  # (65, 16, 65)
# lattice extent of the grid, for the min/max normalisation of the 6-D pose
X_RANGE = (-ORIGIN[0] / 2, (GRID - 1 - ORIGIN[0]) / 2)  # studs
Y_RANGE = (-ORIGIN[1] / 2, (GRID - 1 - ORIGIN[1]) / 2)  # plates
YAW_MAX = 3


def pose_bins(pose: Pose) -> tuple[int, int, int]:
    """The (x, y, z) bins of a pose, clipped into the grid."""
    hx, y, hz = pose.half
    raw = (hx + ORIGIN[0], 2 * y + ORIGIN[1], hz + ORIGIN[2])
    return tuple(min(max(v, 0), GRID - 1) for v in raw)  # type: ignore[return-value]


def bins_pose(bx: int, by: int, bz: int, yaw: int) -> Pose:
    """The lattice pose of (x, y, z) bins (an odd y bin rounds down to a whole plate)."""
    return Pose.from_half(bx - ORIGIN[0], (by - ORIGIN[1]) // 2, bz - ORIGIN[2], yaw)


def fold_yaw(part: Part, yaw: int) -> int:
    """The representative (smallest) yaw of `yaw`'s symmetry class."""
    return int(part.yaw_classes[yaw % 4])


def _unit(v: float, lo: float, hi: float) -> float:
    return (v - lo) / (hi - lo) if hi > lo else 0.0


def pose6(pose: Pose) -> list[float]:
    """The 6-D pose (x, y, z, Euler x, y, z) normalised per component by its min/max."""
    return [
        _unit(pose.x, *X_RANGE),
        _unit(pose.y, *Y_RANGE),
        _unit(pose.z, *X_RANGE),
        0.0,  # the lattice has no roll or pitch: their min equals their max
        _unit(pose.yaw, 0, YAW_MAX),
        0.0,
    ]

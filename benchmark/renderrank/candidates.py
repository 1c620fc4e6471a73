"""render-rank's candidates for one part (docs/models/render-rank.md, "Candidates").

Three sets, merged: the current pose (row 0), render-compare's finalists, and a global sweep
over every lattice position of the predicted shape's extent at the heights of its free studs
and on the ground, every distinct yaw, scored by a coarse cheap pass and cut to the best few
dozen, so that a part whose assembler pose is nowhere near the truth can still be found.
Merging keys each pose by its lattice position and its yaw's symmetry class, so two
candidates that the labeller would call the same pose are one row and labels never contradict.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legoeca.assembly import Assembly, Pose

#: A candidate's validity class on the predicted shape: it fits and locks; it is refused for a
#: reason a move may still end on (loose: floating, unlocked studs); refused outright.
VALID, LOOSE, HARD = 0, 1, 2
#: Which set a merged candidate came from (bit flags; a pose found by several has several).
FROM_CURRENT, FROM_RC, FROM_SWEEP = 1, 2, 4


@dataclass(frozen=True)
class Candidates:
    """Merged candidate poses of one part: row 0 is the current pose; ``sources`` holds each
    row's set flags, ``rough`` its cheap dE (inf where the row was not cheaply scored)."""

    poses: list[Pose]
    sources: np.ndarray
    rough: np.ndarray


def sweep_rows(shape: Assembly, yaws: list[int], margin: int) -> np.ndarray:
    """Rows (hx, y, hz, yaw): the shape's extent (placed keypoints, widened by ``margin``
    half studs) at every free-stud height and on the ground; empty on an empty shape."""
    if not len(shape):
        return np.zeros((0, 4), np.int64)
    halves = np.rint(2 * np.array([(p.pose.x, p.pose.z) for p in shape.placements]))
    lo = np.maximum(halves.min(axis=0).astype(np.int64) - margin, -64)
    hi = np.minimum(halves.max(axis=0).astype(np.int64) + margin, 64)
    levels = np.union1d(shape.free_points()[0][:, 1], [0])
    gx, gz = (
        g.ravel()
        for g in np.meshgrid(
            np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij"
        )
    )
    rows = np.empty((len(levels), len(yaws), gx.size, 4), np.int64)
    rows[..., 0], rows[..., 2] = gx, gz
    rows[..., 1] = levels[:, None, None]
    rows[..., 3] = np.asarray(yaws)[None, :, None]
    return rows.reshape(-1, 4)


def canonical_key(pose: Pose, yaw_classes: tuple[int, ...]) -> tuple[int, int, int, int]:
    """A pose's identity for the labeller: lattice position and the yaw's symmetry class."""
    hx, y, hz = pose.half
    return hx, y, hz, yaw_classes[pose.yaw % 4]


def merge(
    current: Pose,
    groups: list[tuple[int, list[Pose], np.ndarray]],
    yaw_classes: tuple[int, ...],
) -> Candidates:
    """Row 0 = ``current``, then each group's (flag, poses, rough) in order, keeping the
    first row of each symmetry-equivalent pose and OR-ing the flags of the rest into it."""
    index: dict[tuple, int] = {canonical_key(current, yaw_classes): 0}
    poses, sources, rough = [current], [FROM_CURRENT], [np.inf]
    for flag, group, scores in groups:
        for pose, score in zip(group, scores, strict=True):
            key = canonical_key(pose, yaw_classes)
            at = index.get(key)
            if at is None:
                index[key] = len(poses)
                poses.append(pose)
                sources.append(flag)
                rough.append(float(score))
            else:
                sources[at] |= flag
                rough[at] = min(rough[at], float(score))
    return Candidates(poses, np.array(sources, np.int64), np.array(rough, np.float64))


def validity_classes(shape: Assembly, part_id: str, poses: list[Pose]) -> np.ndarray:
    """VALID / LOOSE / HARD of each pose, exactly as ``shape.check``'s reason classes them,
    for all poses at once: valid by ``Assembly.check_many``; hard by ``Assembly.blocked_many``
    (below the ground, outside the grid, overlapping: render-compare's ``HARD_REASONS``);
    loose otherwise."""
    rows = np.array([(*p.half, p.yaw) for p in poses], np.int64).reshape(-1, 4)
    out = np.full(len(rows), HARD, np.int64)
    free = np.flatnonzero(~shape.blocked_many(part_id, rows))  # a refused pose is not valid
    out[free] = np.where(shape.check_many(part_id, rows[free]), VALID, LOOSE)
    return out

"""MEPNet-style lifting: candidate 3-D placements from connection alignments.

The rules are docs/reference/conventions.md §4.

Every pairing of one of the new part's connection points with a free connection point of the
shape (its anti-studs on free studs, or its studs under free anti-studs) fixes a translation;
each pairing is a vote for it, so a part seated on many studs gets many votes. Which of these
translations the image supports is decided by the caller (`scoring`); here only geometry.
Poses are rows (hx, y, hz, yaw): half studs, plates, half studs, quarter turns.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..assembly import Assembly
from ..parts import Part
from .templates import HALF_UNITS_LDU, Projection


def connection_candidates(
    shape: Assembly, part: Part, yaws: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Unique translations (C, 4) of (hx, y, hz, yaw), sorted, that mate a connection point of
    `part` with a free one of `shape`, and the number of pairings that vote for each (C,)."""
    free_s, free_a = shape.free_points()
    keys = [_row_keys(t, yaw) for t, yaw in pairings(free_s, free_a, part, yaws)]
    if not keys:
        return np.zeros((0, 4), np.int32), np.zeros(0, np.int64)
    unique, votes = np.unique(np.concatenate(keys), return_counts=True)
    poses = _key_rows(unique)
    keep = poses[:, 1] >= 0
    return poses[keep], votes[keep]


def pairings(
    free_studs: np.ndarray, free_anti: np.ndarray, part: Part, yaws: list[int]
) -> Iterator[tuple[np.ndarray, int]]:
    """Per yaw and kind of mating (the part's anti-studs on free studs, its studs under free
    anti-studs), the translations (N, 3) of every pairing, one per pair of points."""
    for yaw in yaws:
        anti, stud = part.antistuds_at(yaw).astype(np.int32), part.studs_at(yaw).astype(np.int32)
        for free, own in ((free_studs, anti), (free_anti, stud)):
            if len(free) and len(own):
                yield (free[:, None, :] - own[None, :, :]).reshape(-1, 3), yaw


# A pose row as one int64 whose order is the rows' lexicographic order: 16 bits for each
# coordinate (offset to be non-negative) and 8 for the yaw, so a 1-D unique does the work of
# `np.unique(rows, axis=0)` (the same rows, order and counts) at a tenth of the cost.
_OFFSET = 1 << 15


def _row_keys(t: np.ndarray, yaw: int) -> np.ndarray:
    """Keys of the rows (t[i], yaw) for translations t (N, 3) within +-2^15."""
    k = t.astype(np.int64) + _OFFSET
    return (k[:, 0] << 40) | (k[:, 1] << 24) | (k[:, 2] << 8) | np.int64(yaw)


def _key_rows(keys: np.ndarray) -> np.ndarray:
    """The (N, 4) int32 rows of `_row_keys` keys."""
    mask = np.int64(0xFFFF)
    return np.column_stack(
        [
            (keys >> 40) - _OFFSET,
            ((keys >> 24) & mask) - _OFFSET,
            ((keys >> 8) & mask) - _OFFSET,
            keys & np.int64(0xFF),
        ]
    ).astype(np.int32)


def ground_candidates(
    proj: Projection, evidence: np.ndarray, part: Part, yaws: list[int], radius: int
) -> tuple[np.ndarray, np.ndarray]:
    """Ground poses (y = 0) within `radius` half studs of the point on the part's mid-height
    plane behind the centroid of the positive evidence (one vote each)."""
    pos = evidence > 0.25
    if pos.any():
        rows, cols = np.nonzero(pos)
        target = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    else:
        target = np.array([evidence.shape[1] / 2, evidence.shape[0] / 2])
    y0 = part.spec.height * HALF_UNITS_LDU[1] / 2
    rhs = target - proj.b - proj.a[:, 1] * y0
    xz = np.linalg.lstsq(proj.a[:, [0, 2]], rhs, rcond=None)[0]
    cx, cz = (int(round(v / HALF_UNITS_LDU[0])) for v in xz)
    d = np.arange(-radius, radius + 1)
    gx, gz = np.meshgrid(cx + d, cz + d, indexing="ij")
    out = [
        np.column_stack([gx.ravel(), np.zeros(gx.size, int), gz.ravel(), np.full(gx.size, yaw)])
        for yaw in yaws
    ]
    poses = np.concatenate(out).astype(np.int32)
    return poses, np.ones(len(poses), np.int64)

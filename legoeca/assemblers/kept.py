"""Candidate scores kept across the rounds of the greedy loop.

A placed part changes the working depth map and its colour's evidence table only on the
pixels of its footprint. A candidate's score reads the table and the depth map only at the
pixels its template's points project to, and the box around those pixels is known exactly
(the projection floors a sum that grows with the point's image coordinate), so a candidate
whose box misses the footprint's box keeps its score to the bit (docs/models/default-assembler.md,
"Speed").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lifting import _row_keys


@dataclass(frozen=True)
class KeptScores:
    """Scores of one part type's candidates, with the pixel box each read (padded rows and
    columns, inclusive), sorted by pose key; `valid` is cleared where a placement since then
    touched the box."""

    keys: np.ndarray  # (C,) int64, sorted
    scores: np.ndarray  # (C,) float32
    boxes: np.ndarray  # (C, 4) int64: row lo, row hi, col lo, col hi
    valid: np.ndarray  # (C,) bool

    @classmethod
    def of(cls, poses: np.ndarray, scores: np.ndarray, boxes: np.ndarray) -> KeptScores:
        keys = pose_keys(poses)
        order = np.argsort(keys, kind="stable")
        return cls(keys[order], scores[order], boxes[order], np.ones(len(keys), bool))

    def lookup(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(found (C,) bool, index into the kept arrays (C,)) of each pose row: found where
        the pose was scored and nothing placed since touched its pixels."""
        keys = pose_keys(poses)
        at = np.minimum(np.searchsorted(self.keys, keys), max(len(self.keys) - 1, 0))
        if not len(self.keys):
            return np.zeros(len(keys), bool), at
        return (self.keys[at] == keys) & self.valid[at], at

    def touch(self, box: np.ndarray) -> None:
        """A placement changed pixels inside `box` (row lo, row hi, col lo, col hi)."""
        b = self.boxes
        miss = (b[:, 1] < box[0]) | (b[:, 0] > box[1]) | (b[:, 3] < box[2]) | (b[:, 2] > box[3])
        np.logical_and(self.valid, miss, out=self.valid)


def pose_keys(poses: np.ndarray) -> np.ndarray:
    """One int64 per pose row (hx, y, hz, yaw), equal for equal rows (`lifting._row_keys`)."""
    return _row_keys(poses[:, :3], poses[:, 3].astype(np.int64))


def pixel_box(pixels: np.ndarray, width: int) -> np.ndarray:
    """(row lo, row hi, col lo, col hi) of flat padded pixel indices (a row is `width` long)."""
    rows, cols = pixels // width, pixels % width
    return np.array([rows.min(), rows.max(), cols.min(), cols.max()], np.int64)

"""Seats: the valid lattice poses at which a part can mate with the shape before the step, the
candidates of SCANet's seat head (our addition, docs/models/scanet.md).

A seat is a row (hx, y, hz, yaw) in half studs, plates, half studs and quarter turns, at one
representative yaw per symmetry class. Seats are the MEPNet-style connection candidates
(`legoeca.assemblers.lifting`) that pass the validity rules, so the head only ever chooses
between poses a builder could actually make.
"""

from __future__ import annotations

import numpy as np

from legoeca.assemblers import connection_candidates
from legoeca.assembly import Assembly, Pose
from legoeca.parts import Part


def part_seats(shape: Assembly, part: Part, limit: int) -> np.ndarray:
    """At most `limit` seats (C, 4) int64 of `part` on `shape`: the most-voted first (a part
    seated on more studs has more votes), ties in row order."""
    poses, votes = connection_candidates(shape, part, part.distinct_yaws)
    valid = shape.check_many(part.id, poses)
    poses, votes = poses[valid], votes[valid]
    order = np.argsort(-votes, kind="stable")[:limit]
    return poses[order].astype(np.int64).reshape(-1, 4)


def seat_index(seats: np.ndarray, part: Part, truth: Pose) -> int:
    """The row of `seats` that is `truth` (same position, equivalent yaw), or -1."""
    hx, y, hz = truth.half
    hit = (
        (seats[:, 0] == hx)
        & (seats[:, 1] == y)
        & (seats[:, 2] == hz)
        & (seats[:, 3] == part.yaw_classes[truth.yaw % 4])
    )
    rows = np.flatnonzero(hit)
    return int(rows[0]) if len(rows) else -1


def with_current(seats: np.ndarray, part: Part, current: Pose) -> np.ndarray:
    """The assembler's own pose (yaw folded) as row 0, then the seats without it: the head
    compares keeping the position with every move (row 0 need not be a valid seat)."""
    row = np.array([[*current.half, part.yaw_classes[current.yaw % 4]]], np.int64)
    rest = seats[np.arange(len(seats)) != seat_index(seats, part, current)]
    return np.concatenate([row, rest.reshape(-1, 4)])

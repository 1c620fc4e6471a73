"""The correction policies (docs/models/scanet.md "Correction policies"): from head outputs to
(status, pose), one function per name in `POLICIES`.

`paper` is the paper's own: the argmax status decides; `correct` keeps the assembler's pose,
`position` replaces its position by the per-axis argmax bins (y over whole-plate bins only, so
it is always a lattice pose), `rotation` its yaw by the rotation head's argmax, `both` both.
A predicted yaw equivalent to the assembler's under the part's symmetry keeps the
assembler's, any other folds to its class representative. It never reads the seat head.
With `threshold` set, a part is called wrong only when P(not correct) >= threshold.

The others read the seat head (our addition): `seat-position` takes a new position from the
best seat that fits the status (at the assembler's yaw class for `position`, at another one
for `both`, scored with the rotation head; never the assembler's position); `seat-check`
moves to that seat only when the seat head gives it more probability than keeping the
assembler's position; `seats` lets the seat head alone decide (its most likely seat: row 0
keeps the position), and with `threshold` set moves a part only when the seat head gives
keeping its pose less than 1 - threshold. Without a fitting seat, each falls back to the
paper's pose.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from legoeca.assembly import STATUSES, Pose
from legoeca.parts import Part

from .config import GRID
from .lattice import ORIGIN, bins_pose, fold_yaw


@dataclass(frozen=True)
class PartHeads:
    """One part's head outputs as probabilities: `status` (4,), `rotation` (4,), `x`, `y`, `z`
    (130,) each, and optionally the part's seats with the seat head's probabilities."""

    status: np.ndarray
    rotation: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    seats: np.ndarray | None = None  # (C, 4) lattice rows (hx, y, hz, yaw)
    seat: np.ndarray | None = None  # (C,) their probabilities

    @property
    def has_seats(self) -> bool:
        return self.seats is not None and self.seat is not None and len(self.seats) > 0


def part_heads(
    probs: dict[str, np.ndarray], seats: np.ndarray, seat_mask: np.ndarray, b: int, p: int
) -> PartHeads:
    """Part p of example b from a batch's softmaxed head outputs (B, P, ...) and its padded
    `seats` (B, P, C, 4) / `seat_mask` (B, P, C)."""
    real = seat_mask[b, p]
    return PartHeads(
        *(probs[k][b, p] for k in ("status", "rotation", "x", "y", "z")),
        seats=seats[b, p][real],
        seat=probs["seats"][b, p][real],
    )


def decide_status(status: np.ndarray, threshold: float | None = None) -> str:
    """The argmax status; with a threshold, `correct` unless P(not correct) >= threshold
    (then the most likely wrong status). `status` must be probabilities for a threshold."""
    if threshold is None:
        return STATUSES[int(np.argmax(status))]
    if 1.0 - float(status[0]) < threshold:
        return "correct"
    return STATUSES[1 + int(np.argmax(status[1:]))]


def best_position(heads: PartHeads, part: Part | None = None, yaw: int = 0) -> tuple[int, int, int]:
    """Per-axis argmax bins; y only over whole-plate bins (same parity as the origin's). With
    `part`, only over the bins where the part at `yaw` stays inside the grid, as the benchmark
    requires of an answer (the grid is a box, so this holds per axis)."""
    allowed = np.ones((3, GRID), bool)
    allowed[1, (ORIGIN[1] + 1) % 2 :: 2] = False
    if part is not None:
        vox, bins = part.voxels_at(yaw), np.arange(GRID)
        allowed &= (bins + vox.min(0)[:, None] >= 0) & (bins + vox.max(0)[:, None] < GRID)
    scores = [np.asarray(h, float) for h in (heads.x, heads.y, heads.z)]
    x, y, z = (
        int(np.argmax(np.where(ok, v, -np.inf))) for ok, v in zip(allowed, scores, strict=True)
    )
    return x, y, z


def _at(rows: np.ndarray, pose: Pose) -> np.ndarray:
    """Which seat rows (C, 4) lie at `pose`'s position, whatever their yaw, (C,) bool."""
    return (rows[:, :3] == np.array(pose.half)).all(1)


def _same_yaw(part: Part, rows: np.ndarray, yaw: int) -> np.ndarray:
    """Which seat rows (C, 4) have a yaw equivalent to `yaw` under the part's symmetry (the
    answer for each of the 4 yaws, looked up per row)."""
    same = np.array([part.yaws_equivalent(y, yaw) for y in range(4)], bool)
    return same[np.asarray(rows[:, 3], np.int64) % 4]


def best_seat(part: Part, current: Pose, heads: PartHeads, status: str) -> Pose | None:
    """The most likely seat for a part whose position is wrong: at the assembler's yaw class
    for `position`, at another one for `both` (seat and yaw probabilities multiplied); never
    at the assembler's position. None when no seat fits, or the status keeps the position."""
    if status not in ("position", "both") or not heads.has_seats:
        return None
    rows = np.asarray(heads.seats)
    same_yaw = _same_yaw(part, rows, current.yaw)
    fits = ~_at(rows, current) & (same_yaw if status == "position" else ~same_yaw)
    if not fits.any():
        return None
    with np.errstate(divide="ignore"):
        score = np.log(np.asarray(heads.seat, float))
        if status == "both":
            score = score + np.log(np.asarray(heads.rotation, float))[rows[:, 3]]
    score = np.where(fits, score, -np.inf)
    row = rows[int(np.argmax(score))]
    yaw = current.yaw if status == "position" else int(row[3])
    return Pose.from_half(int(row[0]), int(row[1]), int(row[2]), yaw)


def keeps_position(heads: PartHeads, current: Pose, move: Pose) -> bool:
    """Whether the seat head gives keeping the assembler's position at least the probability
    of moving to `move` (False without seats, or when `current` is not among them)."""
    if not heads.has_seats:
        return False
    rows, p = np.asarray(heads.seats), np.asarray(heads.seat, float)
    here, there = _at(rows, current), _at(rows, move)
    return bool(here.any()) and p[here].max() >= (p[there].max() if there.any() else 0.0)


def seat_decision(
    part: Part, current: Pose, heads: PartHeads, threshold: float | None = None
) -> tuple[str, Pose] | None:
    """The `seats` policy: the seat head's most likely seat, with the status it implies
    (None without seats); with a threshold, the part keeps its pose unless the seat head's
    P(not the assembler's pose) >= threshold."""
    if not heads.has_seats:
        return None
    rows, p = np.asarray(heads.seats), np.asarray(heads.seat, float)
    if threshold is not None:
        keep = _at(rows, current) & _same_yaw(part, rows, current.yaw)
        if 1.0 - float(p[keep].sum()) < threshold:
            return "correct", current
    row = rows[int(np.argmax(p))]
    moved = tuple(int(v) for v in row[:3]) != current.half
    turned = not part.yaws_equivalent(int(row[3]), current.yaw)
    yaw = int(row[3]) if turned else current.yaw
    status = STATUSES[int(moved) + 2 * int(turned)]
    return status, Pose.from_half(int(row[0]), int(row[1]), int(row[2]), yaw)


def _new_yaw(part: Part, current: Pose, heads: PartHeads, status: str) -> int:
    """The rotation head's yaw when the status says the yaw is wrong (folded to its class;
    the assembler's when equivalent), else the assembler's."""
    yaw = int(np.argmax(heads.rotation))
    if status in ("rotation", "both") and not part.yaws_equivalent(yaw, current.yaw):
        return fold_yaw(part, yaw)
    return current.yaw


def _heads_pose(part: Part, current: Pose, heads: PartHeads, status: str) -> Pose:
    """The paper's new pose for a status: the per-axis argmax position where the status says
    the position is wrong, the rotation head's yaw where it says the yaw is wrong."""
    yaw = _new_yaw(part, current, heads, status)
    if status in ("position", "both"):
        bx, by, bz = best_position(heads, part, yaw)
        return bins_pose(bx, by, bz, yaw)
    return Pose(current.x, current.y, current.z, yaw)


def paper_policy(
    part: Part, current: Pose, heads: PartHeads, threshold: float | None = None
) -> tuple[str, Pose]:
    """The paper's policy: the status head decides, the position and rotation heads give the
    new pose; the seats are never read."""
    status = decide_status(heads.status, threshold)
    return status, _heads_pose(part, current, heads, status)


def seat_position_policy(
    part: Part, current: Pose, heads: PartHeads, threshold: float | None = None
) -> tuple[str, Pose]:
    """The paper's, with a new position taken from the best seat that fits the status (the
    per-axis argmax where none fits)."""
    status = decide_status(heads.status, threshold)
    seat = best_seat(part, current, heads, status)
    return status, seat if seat is not None else _heads_pose(part, current, heads, status)


def seat_check_policy(
    part: Part, current: Pose, heads: PartHeads, threshold: float | None = None
) -> tuple[str, Pose]:
    """`seat-position`, but a move to a seat happens only when the seat head gives that seat
    more probability than keeping the assembler's position."""
    status = decide_status(heads.status, threshold)
    seat = best_seat(part, current, heads, status)
    if seat is not None and keeps_position(heads, current, seat):
        if status == "position":
            return "correct", current
        return "rotation", Pose(current.x, current.y, current.z, seat.yaw)
    return status, seat if seat is not None else _heads_pose(part, current, heads, status)


def seats_policy(
    part: Part, current: Pose, heads: PartHeads, threshold: float | None = None
) -> tuple[str, Pose]:
    """The seat head alone decides (`seat_decision`); the paper's policy without seats."""
    decided = seat_decision(part, current, heads, threshold)
    return decided if decided is not None else paper_policy(part, current, heads, threshold)


# every policy by name (docs/models/scanet.md "Correction policies"); `paper` is the default
POLICIES: dict[str, Callable[..., tuple[str, Pose]]] = {
    "paper": paper_policy,
    "seat-position": seat_position_policy,
    "seat-check": seat_check_policy,
    "seats": seats_policy,
}


def correct_part(
    part: Part,
    current: Pose,
    heads: PartHeads,
    threshold: float | None = None,
    policy: str = "paper",
) -> tuple[str, Pose]:
    """The (status, pose) `policy` (a name in `POLICIES`, declared in
    `benchmark.scanet.options`) gives one part whose assembler pose is `current`."""
    return POLICIES[policy](part, current, heads, threshold)


def correct_parts(
    parts: Sequence[Part],
    current: Sequence[Pose],
    heads: Sequence[PartHeads],
    threshold: float | None = None,
    policy: str = "paper",
) -> list[tuple[str, Pose]]:
    """The policy applied to every part of a step."""
    return [
        correct_part(p, c, h, threshold, policy)
        for p, c, h in zip(parts, current, heads, strict=True)
    ]

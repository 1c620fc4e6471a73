"""SCANet's correction policies by name (docs/models/scanet.md "Correction policies"): `paper` is
the paper's own and never reads the seat head; the seat policies keep their own names."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from benchmark.errors import BenchError
from benchmark.registry import corrector_options
from benchmark.scanet.config import GRID
from benchmark.scanet.lattice import pose_bins
from benchmark.scanet.policy import POLICIES, PartHeads, correct_part, correct_parts
from legoeca.assembly import Assembly, Pose
from legoeca.parts import default_catalog

CUR = Pose(1.5, 3, -2.0, 1)  # bins x 68, y 22, z 61


class Untouchable:
    """Stands in for the seats: any use of it (reading, comparing, its length) fails."""

    def _fail(self, *args, **kwargs):
        raise AssertionError("the seat head was read")

    __getattr__ = __len__ = __bool__ = __iter__ = __getitem__ = __array__ = _fail
    __eq__ = __lt__ = __gt__ = __float__ = __int__ = _fail
    __hash__ = None


def heads(status, rotation, x, y, z, seats=None, seat=None) -> PartHeads:
    """Head probabilities: a class index is one-hot, an array is taken as given."""

    def dist(n, v):
        return np.eye(n)[v] if np.ndim(v) == 0 else np.asarray(v, float)

    return PartHeads(
        dist(4, status), dist(4, rotation), dist(GRID, x), dist(GRID, y), dist(GRID, z), seats, seat
    )


@pytest.fixture(scope="module")
def parts():
    cat = default_catalog()
    return cat["2357"], cat["3004"]  # yaw classes 0123 and 0101


def test_every_policy_is_a_value_of_the_correctors_policy_option():
    for name in POLICIES:
        assert corrector_options("scanet", {"policy": name})["policy"] == name


@pytest.mark.parametrize("status", [0, 1, 2, 3])
def test_paper_policy_never_reads_the_seats(parts, status):
    asym, _ = parts
    untouchable = heads(status, 3, 60, 22, 70, seats=Untouchable(), seat=Untouchable())
    plain = heads(status, 3, 60, 22, 70)
    for threshold in (None, 0.5):
        assert correct_part(asym, CUR, untouchable, threshold) == correct_part(
            asym, CUR, plain, threshold
        )
    if status in (1, 3):  # the seat policies do read them
        with pytest.raises(AssertionError, match="seat head was read"):
            correct_part(asym, CUR, untouchable, policy="seat-position")


def test_paper_policy_gives_the_heads_argmax_whatever_the_seats_say(parts):
    asym, two_fold = parts
    # a seat at the assembler's yaw that the seat policies take: the paper's ignores it
    seats = np.array([[*CUR.half, 1], [4, 2, 4, 1], [6, 1, 6, 3]])
    seat = np.array([0.05, 0.9, 0.05])
    h = heads(1, 0, 60, 22, 70, seats=seats, seat=seat)
    assert correct_part(asym, CUR, h, policy="seat-position") == ("position", Pose(2, 2, 2, 1))
    # position: x bin 60 -> -2.5, y bin 22 -> 3, z bin 70 -> 2.5; the yaw stays
    assert correct_part(asym, CUR, h) == ("position", Pose(-2.5, 3, 2.5, 1))
    # y over whole plates only: the odd bin 25 is skipped for the best even one, 24 (y 4)
    y = np.zeros(GRID)
    y[25], y[24] = 0.9, 0.5
    both = dataclasses.replace(h, status=np.eye(4)[3], rotation=np.eye(4)[2], y=y)
    assert correct_part(asym, CUR, both) == ("both", Pose(-2.5, 4, 2.5, 2))
    # rotation: the rotation head's argmax, folded by the part's symmetry; the position stays
    turn = dataclasses.replace(h, status=np.eye(4)[2], rotation=np.eye(4)[2])
    assert correct_part(asym, CUR, turn) == ("rotation", Pose(1.5, 3, -2.0, 2))
    assert correct_part(two_fold, CUR, turn) == ("rotation", Pose(1.5, 3, -2.0, 0))
    same = dataclasses.replace(turn, rotation=np.eye(4)[3])  # yaw 3 is yaw 1 for a 2-fold part
    assert correct_part(two_fold, CUR, same) == ("rotation", CUR)
    # correct: the assembler's pose, whatever the pose heads say
    assert correct_part(asym, CUR, dataclasses.replace(h, status=np.eye(4)[0])) == ("correct", CUR)
    # the argmax status decides
    soft = dataclasses.replace(h, status=np.array([0.3, 0.2, 0.4, 0.1]))
    assert correct_part(asym, CUR, soft) == ("rotation", Pose(1.5, 3, -2.0, 0))


def test_paper_policy_threshold_on_p_not_correct(parts):
    asym, _ = parts
    h = heads([0.6, 0.3, 0.05, 0.05], 0, 60, 22, 70, seats=Untouchable(), seat=Untouchable())
    assert correct_part(asym, CUR, h) == ("correct", CUR)
    assert correct_part(asym, CUR, h, threshold=0.5) == ("correct", CUR)  # 0.4 < 0.5
    assert correct_part(asym, CUR, h, threshold=0.4) == ("position", Pose(-2.5, 3, 2.5, 1))
    low = dataclasses.replace(h, status=np.array([0.45, 0.3, 0.05, 0.2]))
    assert correct_part(asym, CUR, low) == ("correct", CUR)  # the argmax
    assert correct_part(asym, CUR, low, threshold=0.5) == ("position", Pose(-2.5, 3, 2.5, 1))
    assert correct_part(asym, CUR, low, threshold=0.6) == ("correct", CUR)  # 0.55 < 0.6


def test_correct_parts_applies_the_named_policy_to_every_part(parts):
    asym, two_fold = parts
    seats = np.array([[*CUR.half, 1], [4, 2, 4, 1]])
    h = heads(1, 0, 60, 22, 70, seats=seats, seat=np.array([0.1, 0.9]))
    for name, policy in POLICIES.items():
        got = correct_parts([asym, two_fold], [CUR, CUR], [h, h], 0.5, name)
        assert got == [policy(asym, CUR, h, 0.5), policy(two_fold, CUR, h, 0.5)]
    assert correct_parts([asym], [CUR], [h]) == [("position", Pose(-2.5, 3, 2.5, 1))]
    with pytest.raises(BenchError, match="option 'policy': 'best' is not one of paper, seat-"):
        corrector_options("scanet", {"policy": "best"})


def test_paper_positions_keep_the_part_inside_the_grid(parts):
    """The argmax runs over the bins where the part stays in the 130³ grid (the benchmark
    refuses an answer that leaves it): the most likely of those, here the nearest."""
    asym, _ = parts
    shape = Assembly(default_catalog())
    near = lambda t: np.exp(-np.abs(np.arange(GRID) - t))  # noqa: E731 (peaks at bin t)
    for x, y, z, yaw in [(129, 128, 0, 0), (0, 129, 129, 1), (128, 0, 1, 3)]:
        h = heads(3, yaw, near(x), near(y), near(z))
        status, pose = correct_part(asym, CUR, h)
        vox = shape.part_voxels(asym, pose)
        assert status == "both" and pose.yaw == yaw
        assert vox.min() >= 0 and vox.max() < GRID
        local = asym.voxels_at(yaw)
        lo, hi = -local.min(0), GRID - 1 - local.max(0)
        want = np.clip([x, y, z], lo, hi)
        want[1] -= (want[1] - 16) % 2 if want[1] == hi[1] else -((want[1] - 16) % 2)
        assert pose_bins(pose) == tuple(int(v) for v in want)


def test_same_yaw_of_seat_rows_is_the_parts_own_equivalence():
    """The per-row yaw test the seat policies use equals `Part.yaws_equivalent` row by row,
    for every part of the catalog and every yaw."""
    from benchmark.scanet.policy import _same_yaw

    rows = np.zeros((9, 4), np.int64)
    rows[:, 3] = [0, 1, 2, 3, 3, 2, 1, 0, 2]
    for part in default_catalog():
        for yaw in range(4):
            want = [part.yaws_equivalent(int(y), yaw) for y in rows[:, 3]]
            assert _same_yaw(part, rows, yaw).tolist() == want, (part.id, yaw)

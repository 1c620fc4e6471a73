"""Per-type Hungarian matching and the four statuses on hand-built cases (FACTS §6)."""

import pytest

from legoeca.assembly import Placement, Pose
from legoeca.labels import all_correct, dedupe, match_and_label, match_cost
from legoeca.parts import default_catalog


@pytest.fixture(scope="module")
def cat():
    return default_catalog()


def truth(*parts):
    return [Placement(pid, Pose(*pose), 4) for pid, pose in parts]


def statuses(labels):
    return [lab.status for lab in labels]


def test_part_moved_one_stud_is_a_position_error(cat):
    gt = truth(("3003", (0, 3, 0, 0)))
    labels = match_and_label(cat, gt, [Pose(1, 3, 0, 0)])
    assert statuses(labels) == ["position"]
    assert labels[0].correct == Pose(0, 3, 0, 0) and labels[0].predicted == Pose(1, 3, 0, 0)


def test_one_plate_higher_is_a_position_error(cat):
    gt = truth(("3003", (0, 3, 0, 0)))
    assert statuses(match_and_label(cat, gt, [Pose(0, 4, 0, 0)])) == ["position"]


def test_asymmetric_slope_turned_90_is_a_rotation_error(cat):
    gt = truth(("3040b", (0, 3, 0.5, 0)))
    assert statuses(match_and_label(cat, gt, [Pose(0, 3, 0.5, 1)])) == ["rotation"]
    assert statuses(match_and_label(cat, gt, [Pose(0, 3, 0.5, 2)])) == ["rotation"]


def test_square_brick_turned_90_is_correct(cat):
    gt = truth(("3003", (0, 3, 0, 0)))
    assert statuses(match_and_label(cat, gt, [Pose(0, 3, 0, 1)])) == ["correct"]


def test_two_fold_brick_turned_180_is_correct_but_90_is_not(cat):
    gt = truth(("3001", (0, 3, 0, 0)))
    assert statuses(match_and_label(cat, gt, [Pose(0, 3, 0, 2)])) == ["correct"]
    assert statuses(match_and_label(cat, gt, [Pose(0, 3, 0, 1)])) == ["rotation"]


def test_moved_and_turned_is_both(cat):
    gt = truth(("3040b", (0, 3, 0.5, 0)))
    assert statuses(match_and_label(cat, gt, [Pose(2, 3, 0.5, 3)])) == ["both"]


def test_identical_parts_swapped_are_correct(cat):
    gt = truth(("3001", (0, 3, 0, 0)), ("3001", (4, 3, 0, 1)))
    labels = match_and_label(cat, gt, [Pose(4, 3, 0, 1), Pose(0, 3, 0, 0)])
    assert statuses(labels) == ["correct", "correct"]
    assert [lab.truth_index for lab in labels] == [1, 0]
    assert [lab.correct for lab in labels] == [Pose(4, 3, 0, 1), Pose(0, 3, 0, 0)]
    assert all_correct(labels)


def test_different_types_are_never_matched_across(cat):
    gt = truth(("3003", (0, 3, 0, 0)), ("3001", (5, 3, 0, 0)))
    labels = match_and_label(cat, gt, [Pose(5, 3, 0, 0), Pose(0, 3, 0, 0)])
    assert statuses(labels) == ["position", "position"]
    assert [lab.truth_index for lab in labels] == [0, 1]
    assert not all_correct(labels)


def test_assignment_prefers_exact_then_near(cat):
    gt = truth(("3005", (0, 0, 0, 0)), ("3005", (3, 0, 0, 0)), ("3005", (10, 0, 0, 0)))
    # one exact hit on the middle part, one near the first, one near the last
    pred = [Pose(9, 0, 0, 0), Pose(3, 0, 0, 0), Pose(0, 1, 0, 0)]
    labels = match_and_label(cat, gt, pred)
    assert [lab.truth_index for lab in labels] == [2, 1, 0]
    assert statuses(labels) == ["position", "correct", "position"]


def test_cost_is_zero_only_for_the_same_pose(cat):
    assert match_cost(cat, "3003", Pose(0, 0, 0, 0), Pose(0, 0, 0, 3)) == 0.0
    assert match_cost(cat, "3040b", Pose(0, 0, 0, 0), Pose(0, 0, 0, 1)) == 0.5
    assert match_cost(cat, "3005", Pose(0, 0, 0, 0), Pose(0, 1, 0, 0)) == pytest.approx(0.4)


def test_aliases_are_the_same_type(cat):
    gt = [Placement("3070b", Pose(0, 1, 0, 0), 4), Placement("3070", Pose(2, 1, 0, 0), 4)]
    labels = match_and_label(cat, gt, [Pose(2, 1, 0, 0), Pose(0, 1, 0, 0)])
    assert statuses(labels) == ["correct", "correct"]


def test_length_mismatch_raises(cat):
    with pytest.raises(ValueError):
        match_and_label(cat, truth(("3003", (0, 0, 0, 0))), [])


def test_dedupe_drops_sets_identical_up_to_symmetry_and_order(cat):
    ids = ["3003", "3003", "3040b"]
    a = [Pose(0, 3, 0, 0), Pose(2, 3, 0, 0), Pose(0, 6, 0, 1)]
    same = [Pose(2, 3, 0, 2), Pose(0, 3, 0, 1), Pose(0, 6, 0, 1)]  # swapped, square yaws
    other = [Pose(0, 3, 0, 0), Pose(2, 3, 0, 0), Pose(0, 6, 0, 3)]  # slope turned
    assert dedupe(cat, ids, [a, same, other, a]) == [0, 2]

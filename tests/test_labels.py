"""Lexicographic per-type matching, order independence, `prefer`, and the four statuses."""

import itertools
import random

import pytest

from legoeca.assembly import Placement, Pose, pose_status
from legoeca.labels import (
    all_correct,
    assignment_cost,
    dedupe,
    match_and_label,
    pose_key,
    tier_weights,
)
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


# ---------------------------------------------------------------- order independence


def counts(labels):
    return {s: statuses(labels).count(s) for s in ("correct", "position", "rotation", "both")}


def label_multiset(labels):
    return sorted((lab.part_id, lab.predicted, lab.correct, lab.status) for lab in labels)


def every_order(cat, gt, pred):
    """Labels for every permutation of the predictions and of the truth (one type per case)."""
    for tp in itertools.permutations(gt):
        for pp in itertools.permutations(pred):
            yield match_and_label(cat, list(tp), list(pp))


def test_issue_case_1x1_bricks_keep_the_exact_match_in_every_order(cat):
    gt = truth(("3005", (0, 0, 0, 0)), ("3005", (1, 0, 0, 0)))
    pred = [Pose(-1, 0, 0, 0), Pose(0, 0, 0, 0)]
    for labels in every_order(cat, gt, pred):
        by_pose = {lab.predicted: lab for lab in labels}
        assert by_pose[Pose(0, 0, 0, 0)].status == "correct"
        assert by_pose[Pose(-1, 0, 0, 0)].correct == Pose(1, 0, 0, 0)
        assert counts(labels)["correct"] == 1


def test_issue_case_plates_shifted_two_studs_keep_two_exact_matches_in_every_order(cat):
    gt = truth(*[("3023", (0, 1, z, 0)) for z in (0, 2, 4)])
    pred = [Pose(0, 1, z, 0) for z in (2, 4, 6)]
    seen = set()
    for labels in every_order(cat, gt, pred):
        assert counts(labels) == {"correct": 2, "position": 1, "rotation": 0, "both": 0}
        seen.add(tuple(label_multiset(labels)))
    assert len(seen) == 1  # the same labels, not only the same counts


def test_position_matches_come_before_yaw_matches(cat):
    # slope a at x=0 yaw 0, slope b at x=2 yaw 1; predictions at a's place turned to yaw 1, and at
    # x=-1 with yaw 0. Pairing by yaw (two `position` labels) is nearer in distance; the right
    # place first gives one `rotation` and one `both`, in every order.
    gt = truth(("3040b", (0, 3, 0.5, 0)), ("3040b", (2, 3, 0.5, 1)))
    pred = [Pose(0, 3, 0.5, 1), Pose(-1, 3, 0.5, 0)]
    for labels in every_order(cat, gt, pred):
        assert counts(labels) == {"correct": 0, "position": 0, "rotation": 1, "both": 1}


def test_yaw_matches_break_ties_among_wrong_places(cat):
    # both predictions are misplaced; pairing by yaw gives two `position` labels, the distance
    # alone would give two `both` labels (each prediction is nearer the other-yaw truth)
    gt = truth(("3040b", (0, 3, 0.5, 0)), ("3040b", (10, 3, 0.5, 1)))
    pred = [Pose(9, 3, 0.5, 0), Pose(1, 3, 0.5, 1)]
    for labels in every_order(cat, gt, pred):
        assert counts(labels) == {"correct": 0, "position": 2, "rotation": 0, "both": 0}


def test_symmetric_yaws_are_equivalent_in_matching(cat):
    # 2x4 brick (two-fold): yaw 2 is yaw 0; 2x2 brick (four-fold): every yaw is the same
    gt = truth(("3001", (0, 3, 0, 0)), ("3001", (0, 3, 4, 1)))
    pred = [Pose(0, 3, 4, 3), Pose(0, 3, 0, 2)]
    for labels in every_order(cat, gt, pred):
        assert counts(labels)["correct"] == 2
    gt = truth(("3003", (0, 3, 0, 0)), ("3003", (2, 3, 0, 0)))
    pred = [Pose(2, 3, 0, 3), Pose(0, 3, 0, 1)]
    for labels in every_order(cat, gt, pred):
        assert counts(labels)["correct"] == 2
    # a four-fold-asymmetric slope: yaw 2 is not yaw 0
    gt = truth(("3040b", (0, 3, 0.5, 0)), ("3040b", (0, 3, 4.5, 2)))
    pred = [Pose(0, 3, 4.5, 0), Pose(0, 3, 0.5, 2)]
    for labels in every_order(cat, gt, pred):
        assert counts(labels) == {"correct": 0, "position": 0, "rotation": 2, "both": 0}


PART_POOL = ("3005", "3001", "3040b", "3023", "3003")  # 4-, 2-, 1-fold


def random_step(rng):
    """Several identical parts per type, predictions near the truth (often exact)."""
    gt, pred = [], []
    for pid in rng.sample(PART_POOL, rng.randint(1, 3)):
        for _ in range(rng.randint(1, 4)):
            pose = Pose(
                rng.randint(-3, 3), rng.randint(0, 3), rng.randint(-3, 3), rng.randint(0, 3)
            )
            gt.append(Placement(pid, pose, 4))
            r = rng.random()
            if r < 0.4:
                guess = pose
            elif r < 0.7:  # another truth of the step, or a nudge of this one
                other = rng.choice(gt).pose if rng.random() < 0.5 else pose
                guess = Pose(other.x + rng.choice((-1, 0, 1)), other.y, other.z, other.yaw)
            else:
                guess = Pose(
                    pose.x + rng.choice((-1, 0, 0.5)),
                    pose.y + rng.choice((-1, 0, 1)),
                    pose.z + rng.choice((0, 1)),
                    rng.randint(0, 3),
                )
            pred.append(guess)
    # the assembler answers in list order, so a prediction belongs to its index's type
    return gt, pred


def shuffled_within_types(rng, cat, gt, pred):
    """Permute (truth, prediction) pairs together, then predictions and truths within each type."""
    order = list(range(len(gt)))
    rng.shuffle(order)
    gt, pred = [gt[i] for i in order], [pred[i] for i in order]
    groups = {}
    for i, p in enumerate(gt):
        groups.setdefault(cat[p.part_id].id, []).append(i)
    new_gt, new_pred = list(gt), list(pred)
    for idx in groups.values():
        for src, dst in ((gt, new_gt), (pred, new_pred)):
            perm = list(idx)
            rng.shuffle(perm)
            for a, b in zip(idx, perm, strict=True):
                dst[a] = src[b]
    return new_gt, new_pred


def brute_force_best(cat, gt, pred):
    """Max over all per-type assignments of (#correct, #rotation, #position)."""
    groups = {}
    for i, p in enumerate(gt):
        groups.setdefault(cat[p.part_id].id, []).append(i)
    best = [0, 0, 0]
    for idx in groups.values():
        part = cat[gt[idx[0]].part_id]
        top = (0, 0, 0)
        for perm in itertools.permutations(idx):
            st = [pose_status(part, pred[i], gt[j].pose) for i, j in zip(idx, perm, strict=True)]
            top = max(top, (st.count("correct"), st.count("rotation"), st.count("position")))
        best = [a + b for a, b in zip(best, top, strict=True)]
    return tuple(best)


def test_random_steps_status_counts_never_depend_on_order_and_are_optimal(cat):
    rng = random.Random(8)
    for _ in range(150):
        gt, pred = random_step(rng)
        base = match_and_label(cat, gt, pred)
        c = counts(base)
        assert (c["correct"], c["rotation"], c["position"]) == brute_force_best(cat, gt, pred)
        for lab, p in zip(base, pred, strict=True):
            assert lab.predicted == p and lab.correct == gt[lab.truth_index].pose
            assert cat[lab.part_id].id == cat[gt[lab.truth_index].part_id].id
        assert sorted(lab.truth_index for lab in base) == list(range(len(gt)))
        for _ in range(4):
            g2, p2 = shuffled_within_types(rng, cat, gt, pred)
            again = match_and_label(cat, g2, p2)
            assert counts(again) == c
            assert label_multiset(again) == label_multiset(base)


# ---------------------------------------------------------------- weights and prefer


def test_tier_weights_make_each_tier_outweigh_all_below():
    n = 5
    weights, bound = tier_weights(n, [700, 1, 1, 1, 1])
    for k in range(1, len(weights)):
        below = sum(n * m * w for m, w in zip([700, 1, 1, 1, 1][:k], weights[:k], strict=True))
        assert weights[k] > below
    assert bound == sum(n * m * w for m, w in zip([700, 1, 1, 1, 1], weights, strict=True))


def test_cost_orders_exact_before_position_before_yaw(cat):
    part = cat["3040b"]
    t = [Pose(0, 3, 0.5, 0)]
    exact, rot, pos = Pose(0, 3, 0.5, 0), Pose(0, 3, 0.5, 1), Pose(20, 3, 0.5, 0)
    cost = assignment_cost(part, [exact, rot, pos], t * 3)[:, 0]
    assert cost[0] == 0 and 0 < cost[1] < cost[2]


def test_pose_key_folds_position_and_yaw_class(cat):
    assert pose_key(cat["3001"], Pose(1, 2, 0.5, 2)) == (2, 2, 1, 0, 2)


def test_prefer_keeps_the_unchanged_part_correct(cat):
    gt = truth(("3001", (0, 3, 0, 0)), ("3001", (8, 3, 0, 0)))
    asm = [Pose(0, 3, 0, 0), Pose(5, 3, 0, 0)]  # part 0 right, part 1 wrong
    asm_labels = match_and_label(cat, gt, asm)
    assert statuses(asm_labels) == ["correct", "position"]
    prefer = [lab.truth_index for lab in asm_labels]
    cor = [Pose(0, 3, 0, 0), Pose(0, 3, 0, 2)]  # part 1 moved onto part 0's place
    for order in itertools.permutations(range(2)):
        p = [cor[i] for i in order]
        pref = [prefer[i] for i in order]
        labels = match_and_label(cat, gt, p, prefer=pref)
        assert [labels[order.index(i)].status for i in range(2)] == ["correct", "position"]
    # and permuting the truth (prefer indices follow it) changes nothing either
    labels = match_and_label(cat, gt[::-1], cor, prefer=[1 - j for j in prefer])
    assert statuses(labels) == ["correct", "position"]


def test_prefer_yields_to_the_status_tiers(cat):
    gt = truth(("3001", (0, 3, 0, 0)), ("3001", (8, 3, 0, 0)))
    cor = [Pose(8, 3, 0, 0), Pose(0, 3, 0, 0)]  # swapped onto each other's places
    labels = match_and_label(cat, gt, cor, prefer=[0, 1])
    assert statuses(labels) == ["correct", "correct"]
    assert [lab.truth_index for lab in labels] == [1, 0]


def test_prefer_breaks_distance_ties_between_misplaced_parts(cat):
    gt = truth(("3005", (0, 0, 0, 0)), ("3005", (2, 0, 0, 0)))
    pred = [Pose(1, 0, 0, 0), Pose(1, 0, 0, 0)]  # both halfway: every assignment ties
    assert [lab.truth_index for lab in match_and_label(cat, gt, pred, prefer=[1, 0])] == [1, 0]
    assert [lab.truth_index for lab in match_and_label(cat, gt, pred, prefer=[0, 1])] == [0, 1]


@pytest.mark.parametrize(
    "prefer",
    [[0], [0, 1, 2], [0, 2], [0, -1], [1, 0]],
)
def test_bad_prefer_raises(cat, prefer):
    gt = truth(("3001", (0, 3, 0, 0)), ("3003", (8, 3, 0, 0)))
    with pytest.raises(ValueError, match="prefer"):
        match_and_label(cat, gt, [Pose(0, 3, 0, 0), Pose(8, 3, 0, 0)], prefer=prefer)


def test_dedupe_keeps_the_first_of_each_group_whatever_the_pose_order(cat):
    ids = ["3003", "3003"]
    a = [Pose(0, 3, 0, 0), Pose(2, 3, 0, 0)]
    b = [Pose(2, 3, 0, 1), Pose(0, 3, 0, 3)]  # a with the identical parts swapped and turned
    c = [Pose(4, 3, 0, 0), Pose(2, 3, 0, 0)]
    assert dedupe(cat, ids, [c, a, b]) == [0, 1]
    assert dedupe(cat, ids, [b, c, a]) == [0, 1]

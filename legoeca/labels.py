"""Label an assembler's poses against ground truth (docs/reference/shards.md, "Labels"): match per
part type, then compare.

Matching. Parts of the same type (same LDraw id, aliases folded) are interchangeable, so the
predictions of one type are matched one-to-one to the ground-truth parts of that type. Among all
such assignments the matcher picks one that is best LEXICOGRAPHICALLY on these tiers, each
counted over the pairs of the assignment:

1. most *exact* pairs: same lattice position and symmetry-equivalent yaw (`same_pose`);
2. then most *position* pairs: same lattice position (= same keypoint, the top centre, which a
   yaw about +y leaves in place), any yaw;
3. then most *yaw* pairs: symmetry-equivalent yaw, any position;
4. then most *preferred* pairs, `prefer[i] == j` (only when `prefer` is given, below);
5. then the least total keypoint distance, |(Δx, 0.4·Δy, Δz)| in studs (a plate is 0.4 stud
   high), rounded to 1/1000 stud and capped at 1000 studs, so that it is an exact integer;
6. then a canonical tie-break: predictions and truths are sorted by a canonical pose key (lattice
   position, yaw class, yaw; a prediction's key also holds the key of its preferred truth)
   before solving, and the deterministic solver sees the same matrix whatever the input order.

Tiers 1-5 are one integer cost per pair, sum_k w_k · d_k, with d_k the pair's deficit in tier k
(0 or 1; the distance for tier 5) and weights built from the bottom up: w_5 = 1 and
w_k = 1 + (the largest total that tiers below k can reach over n pairs), so one pair better in
tier k outweighs everything below it. The solver (scipy's `linear_sum_assignment`) computes in
float64; the largest possible total is checked to stay below 2**50, so every sum is an exact
integer (this holds far beyond any real step; a larger group raises ValueError).

Labelling. Each prediction gets `pose_status(part, predicted, matched truth)`: `correct`,
`position`, `rotation` or `both`, and the matched truth is recorded as its correct pose and its
`truth_index`.

Guarantees, per step:
- each label is the status of its prediction against the ground-truth part it is matched to;
  the match is a bijection within each part type and never crosses types;
- the number of `correct` labels is the largest any assignment allows; given that, the number of
  `rotation` labels (right place, wrong yaw) is the largest; given both, the number of
  `position` labels; so the count of each status is a function of the step's sets of poses and
  is invariant to the order of the predictions and of the truth, and to `prefer`;
- the multiset of (part type, predicted pose, matched correct pose, status) is invariant to the
  order of the predictions and of the truth (labels permute with their predictions; among
  identical predictions with identical preferences, which one gets which truth follows their
  input order);
- among assignments equal in tiers 1-3, as many predictions as possible keep their preferred
  truth.

`prefer` and CR/MPR (the benchmark protocol). The corrected poses of a step are labelled with
`prefer` = the `truth_index` of the assembler's labels of the same step. Statuses come first, so
`prefer` never changes how many corrected parts are correct; it only decides, among equally good
labellings, which part is which: each part keeps the ground-truth part it was matched to before
whenever that costs no status. So when a corrector moves a wrong part onto the place that an
identical part already holds correctly, the unchanged part stays matched to its truth and stays
correct, and the moved part is the one that stays wrong: the step counts no correction (CR) and
no break (MPR). When the corrector instead swaps the poses of two identical parts, or moves a
wrong part onto its own or another free correct place, the new exact matches count as they are.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .assembly import Placement, Pose, pose_status
from .parts import Catalog, Part

#: Tier-5 distance unit and cap: 1/1000 stud, at most 1000 studs (the grid is 65 studs wide).
DISTANCE_UNITS_PER_STUD = 1000
DISTANCE_CAP = 1000 * DISTANCE_UNITS_PER_STUD
#: Largest total assignment cost allowed, so float64 sums inside the solver stay exact.
MAX_EXACT_COST = 2**50


@dataclass(frozen=True)
class Label:
    """One predicted part: its type, the predicted pose, the matched correct pose, the status."""

    part_id: str
    predicted: Pose
    correct: Pose
    status: str
    truth_index: int  # which ground-truth part of the step it was matched to


def pose_key(part: Part, pose: Pose) -> tuple[int, int, int, int, int]:
    """Canonical sort key of a pose of `part`: lattice position, yaw class, yaw."""
    return (*pose.half, part.yaw_classes[pose.yaw], pose.yaw)


def distance_units(predicted: Sequence[Pose], truth: Sequence[Pose]) -> np.ndarray:
    """Keypoint distances |(Δx, 0.4·Δy, Δz)| studs as integers (1/1000 stud, capped), all pairs."""
    p = np.array([q.half for q in predicted], dtype=np.float64).reshape(-1, 3)
    t = np.array([q.half for q in truth], dtype=np.float64).reshape(-1, 3)
    d = p[:, None, :] - t[None, :, :]  # half studs, plates, half studs
    tenths_sq = 25 * d[..., 0] ** 2 + 16 * d[..., 1] ** 2 + 25 * d[..., 2] ** 2
    units = np.rint(np.sqrt(tenths_sq) * (DISTANCE_UNITS_PER_STUD / 10))
    return np.minimum(units, DISTANCE_CAP).astype(np.int64)


def tier_weights(n: int, maxima: Sequence[int]) -> tuple[list[int], int]:
    """Weights for tiers given lowest first with their largest per-pair deficits, so that one
    unit in a tier outweighs n pairs at their maxima in all lower tiers; also the largest total."""
    weights, bound = [], 0
    for m in maxima:
        w = bound + 1
        weights.append(w)
        bound += n * m * w
    return weights, bound


def assignment_cost(
    part: Part,
    predicted: Sequence[Pose],
    truth: Sequence[Pose],
    preferred: np.ndarray | None = None,
) -> np.ndarray:
    """The n x n integer cost of the lexicographic tiers (module docstring); `preferred[r, c]`
    marks the pairs `prefer` asks for."""
    n = len(predicted)
    pos_p = np.array([q.half for q in predicted]).reshape(-1, 3)
    pos_t = np.array([q.half for q in truth]).reshape(-1, 3)
    same_pos = (pos_p[:, None, :] == pos_t[None, :, :]).all(axis=-1)
    cls_p = np.array([part.yaw_classes[q.yaw] for q in predicted])
    cls_t = np.array([part.yaw_classes[q.yaw] for q in truth])
    same_yaw = cls_p[:, None] == cls_t[None, :]
    dist = distance_units(predicted, truth)
    not_pref = np.zeros((n, n), bool) if preferred is None else ~preferred
    deficits = [dist, not_pref, ~same_yaw, ~same_pos, ~(same_pos & same_yaw)]  # lowest first
    maxima = [int(dist.max(initial=0))] + [int(d.any()) for d in deficits[1:]]
    weights, bound = tier_weights(n, maxima)
    if bound >= MAX_EXACT_COST:
        raise ValueError(f"{n} parts of type {part.id} in one step: too many to match exactly")
    return sum(np.int64(w) * d.astype(np.int64) for w, d in zip(weights, deficits, strict=True))


def match_and_label(
    catalog: Catalog,
    truth: Sequence[Placement],
    predicted: Sequence[Pose],
    *,
    prefer: Sequence[int] | None = None,
) -> list[Label]:
    """Labels in the order of `predicted`; `predicted[i]` is a pose for part type
    `truth[i].part_id` (the assembler answers in the step's parts-list order). `prefer[i]`, if
    given, is the truth index prediction i was matched to before (module docstring)."""
    if len(predicted) != len(truth):
        raise ValueError(f"{len(predicted)} predicted poses for {len(truth)} parts")
    if prefer is not None:
        _check_prefer(catalog, truth, prefer)
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(truth):
        groups.setdefault(catalog[p.part_id].id, []).append(i)
    matched = [0] * len(truth)
    for part_id, idx in groups.items():
        part = catalog[part_id]
        tkey = {j: pose_key(part, truth[j].pose) for j in idx}
        cols = sorted(idx, key=tkey.__getitem__)
        if prefer is None:
            rows = sorted(idx, key=lambda i: pose_key(part, predicted[i]))
            preferred = None
        else:
            rows = sorted(idx, key=lambda i: (pose_key(part, predicted[i]), tkey[prefer[i]]))
            preferred = np.array([[prefer[i] == j for j in cols] for i in rows])
        cost = assignment_cost(
            part, [predicted[i] for i in rows], [truth[j].pose for j in cols], preferred
        )
        for r, c in zip(*linear_sum_assignment(cost), strict=True):
            matched[rows[r]] = cols[c]
    labels = []
    for i, pose in enumerate(predicted):
        t = truth[matched[i]]
        part = catalog[t.part_id]
        labels.append(Label(t.part_id, pose, t.pose, pose_status(part, pose, t.pose), matched[i]))
    return labels


def _check_prefer(catalog: Catalog, truth: Sequence[Placement], prefer: Sequence[int]) -> None:
    """`prefer` has one truth index per prediction, each of the prediction's own part type."""
    if len(prefer) != len(truth):
        raise ValueError(f"prefer has {len(prefer)} entries for {len(truth)} parts")
    for i, j in enumerate(prefer):
        if not isinstance(j, int | np.integer) or not 0 <= j < len(truth):
            raise ValueError(f"prefer[{i}] = {j!r} is not a truth index below {len(truth)}")
        if catalog[truth[j].part_id].id != catalog[truth[i].part_id].id:
            raise ValueError(
                f"prefer[{i}] = {j} is a {truth[j].part_id}, prediction {i} a {truth[i].part_id}"
            )


def all_correct(labels: Sequence[Label]) -> bool:
    """Whether every part of the example is correct (such examples are kept and marked)."""
    return all(lab.status == "correct" for lab in labels)


def prediction_key(catalog: Catalog, part_ids: Sequence[str], poses: Sequence[Pose]) -> tuple:
    """A prediction set as a multiset of (part id, lattice position, yaw class); sets with equal
    keys get the same multiset of labels up to the raw yaw of symmetric parts."""
    items = []
    for pid, pose in zip(part_ids, poses, strict=True):
        part = catalog[pid]
        items.append((part.id, pose.half, part.yaw_classes[pose.yaw]))
    return tuple(sorted(items))


def dedupe(
    catalog: Catalog, part_ids: Sequence[str], prediction_sets: Sequence[Sequence[Pose]]
) -> list[int]:
    """Indices of the prediction sets to keep for one step: the first of each identical group
    (identical as multisets of (part id, pose up to symmetry)), in their original order."""
    seen: set[tuple] = set()
    keep = []
    for i, poses in enumerate(prediction_sets):
        key = prediction_key(catalog, part_ids, poses)
        if key not in seen:
            seen.add(key)
            keep.append(i)
    return keep

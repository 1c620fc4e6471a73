"""Label an assembler's poses against ground truth (FACTS §6): match per part type, then compare.

Matching. Parts of the same type (same LDraw id, aliases folded) are interchangeable, so each
prediction is matched to a ground-truth part of its own type by a minimum-cost assignment
(scipy's `linear_sum_assignment`, the Hungarian method) with cost
    0                                   if the poses are the same (`same_pose`), else
    |Δkeypoint| in studs + 0.5 if the yaws are not symmetry-equivalent,
where the keypoint difference is (Δx, 0.4·Δy, Δz) studs (a plate is 0.4 stud high). Every
inexact pair costs at least 0.4 (one plate) or 0.5 (a wrong yaw), so the assignment first
maximises exact matches and then prefers near ones. The keypoint is the top centre, which a
yaw about +y leaves in place, so comparing pose positions compares keypoints.

Labelling. Each prediction gets `pose_status(part, predicted, matched truth)`: `correct`,
`position`, `rotation` or `both`, and the matched truth is recorded as its correct pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .assembly import Placement, Pose, pose_status, same_pose
from .parts import Catalog

PLATE_IN_STUDS = 0.4  # 8 LDU / 20 LDU
ROTATION_COST = 0.5


@dataclass(frozen=True)
class Label:
    """One predicted part: its type, the predicted pose, the matched correct pose, the status."""

    part_id: str
    predicted: Pose
    correct: Pose
    status: str
    truth_index: int  # which ground-truth part of the step it was matched to


def match_cost(catalog: Catalog, part_id: str, predicted: Pose, truth: Pose) -> float:
    """Assignment cost of pairing a prediction with a ground-truth pose (module docstring)."""
    part = catalog[part_id]
    if same_pose(part, predicted, truth):
        return 0.0
    d = np.array(
        [predicted.x - truth.x, PLATE_IN_STUDS * (predicted.y - truth.y), predicted.z - truth.z]
    )
    rot = 0.0 if part.yaws_equivalent(predicted.yaw, truth.yaw) else ROTATION_COST
    return float(np.linalg.norm(d)) + rot


def match_and_label(
    catalog: Catalog, truth: Sequence[Placement], predicted: Sequence[Pose]
) -> list[Label]:
    """Labels in the order of `predicted`; `predicted[i]` is a pose for part type
    `truth[i].part_id` (the assembler answers in the step's parts-list order)."""
    if len(predicted) != len(truth):
        raise ValueError(f"{len(predicted)} predicted poses for {len(truth)} parts")
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(truth):
        groups.setdefault(catalog[p.part_id].id, []).append(i)
    matched = [0] * len(truth)
    for part_id, idx in groups.items():
        cost = np.array(
            [[match_cost(catalog, part_id, predicted[i], truth[j].pose) for j in idx] for i in idx]
        )
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            matched[idx[r]] = idx[c]
    labels = []
    for i, pose in enumerate(predicted):
        t = truth[matched[i]]
        part = catalog[t.part_id]
        labels.append(Label(t.part_id, pose, t.pose, pose_status(part, pose, t.pose), matched[i]))
    return labels


def all_correct(labels: Sequence[Label]) -> bool:
    """Whether every part of the example is correct (such examples are kept and marked)."""
    return all(lab.status == "correct" for lab in labels)


def prediction_key(catalog: Catalog, part_ids: Sequence[str], poses: Sequence[Pose]) -> tuple:
    """A prediction set as a multiset of (part id, lattice position, yaw class)."""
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

"""Chamfer distance of each chain's final shape to the ground-truth model, behind one call
(:func:`final_shape_cd`), so the distance computation can be swapped in one place."""

from __future__ import annotations

import math

import numpy as np

from benchmark.metrics import chamfer_distance_twins
from legoeca.assembly import Assembly, Placement
from legoeca.seeds import cd_sampling_seed


def final_shape_cd(
    truth: Assembly, alone: Assembly, corrected: Assembly, points_per_part: int, run_seed: int
) -> dict[str, float]:
    """Chamfer distance (x 1e5) of each Table 1 row's final shape to the ground-truth model.

    The ground truth is sampled with ``Assembly.surface_points`` (``points_per_part`` points
    per part, seeded from the run seed); part i of a predicted shape (same type as
    ground-truth part i) reuses ground-truth part i's samples moved to its predicted pose, so
    a part at exactly the true pose contributes identical points, which are not searched
    (exact)."""
    k = points_per_part
    gt = truth.surface_points(k, cd_sampling_seed(run_seed)).reshape(len(truth.placements), k, 3)
    local = [
        (pts - p.pose.translation_ldu()) @ p.pose.rotation()
        for pts, p in zip(gt, truth.placements, strict=True)
    ]
    out = {"assembler": _cd(gt, local, truth.placements, alone.placements)}
    if corrected.placements == alone.placements:
        out["corrected"] = out["assembler"]
    else:
        out["corrected"] = _cd(gt, local, truth.placements, corrected.placements)
    return out


def _cd(
    gt: np.ndarray, local: list[np.ndarray], truth: list[Placement], predicted: list[Placement]
) -> float:
    """CD of one predicted shape; parts at exactly their true pose share the true samples."""
    if not predicted or not truth:
        return math.nan
    k = gt.shape[1]
    pred = np.concatenate(
        [
            pts @ p.pose.rotation().T + p.pose.translation_ldu()
            for pts, p in zip(local, predicted, strict=False)
        ]
    )
    same = np.array([a.pose == b.pose for a, b in zip(truth, predicted, strict=False)])
    twin_gt = np.zeros(len(truth), bool)
    twin_gt[: len(same)] = same
    for i in np.flatnonzero(same):  # moved there and back: use the true points bit for bit
        pred[i * k : (i + 1) * k] = gt[i]
    return chamfer_distance_twins(
        gt.reshape(-1, 3), pred, np.repeat(twin_gt, k), np.repeat(same, k)
    )

"""The Chamfer distance of legoeca-bench (docs/reference/protocol.md, "Chamfer distance"), exact and
fast.

CD(A, B) = mean_{a in A} min_{b in B} |a - b|^2 + mean_{b in B} min_{a in A} |a - b|^2, after
dividing x, y, z by :data:`CD_NORMALISER_LDU`, times :data:`CD_SCALE`. The nearest neighbours
come from :class:`benchmark.nearest.PointTree`, which returns the same floats as a brute-force
scan; :func:`manual_chamfer` also skips the points it knows sit at distance 0 and builds the
ground-truth tree once for all the shapes of a manual.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from legoeca.assembly import Assembly, Placement

#: Extent of the 130^3 occupancy grid in LDU (x, y, z); Chamfer coordinates are divided by it.
CD_NORMALISER_LDU: tuple[float, float, float] = (1300.0, 520.0, 1300.0)

#: Chamfer distances are reported multiplied by this factor (paper, Table 1 caption).
CD_SCALE = 1e5


def chamfer_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Chamfer distance between two point clouds in LDU, as reported in Table 1 (x 1e5).

    Definition (paper, after Fan et al., CVPR 2017; normalisation from the MEPNet code): see
    the module docstring. Choices: distances are *squared* Euclidean and each direction is a
    *mean* (not a sum), so the two clouds may have different sizes; empty, non-(N, 3) or
    non-finite input raises ``ValueError``. Identical clouds give 0.
    """
    clouds = []
    for name, cloud in (("a", a), ("b", b)):
        arr = np.asarray(cloud, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"chamfer_distance: {name} must have shape (N, 3), got {arr.shape}")
        if arr.shape[0] == 0:
            raise ValueError(f"chamfer_distance: point cloud {name} is empty")
        if not np.isfinite(arr).all():
            raise ValueError(f"chamfer_distance: point cloud {name} has non-finite coordinates")
        clouds.append(arr / np.asarray(CD_NORMALISER_LDU))
    pa, pb = clouds
    none_a, none_b = np.zeros(len(pa), bool), np.zeros(len(pb), bool)
    return _normalised_cd(pa, pb, none_a, none_b, None)


def true_samples(
    truth: Assembly, points_per_part: int, seed: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The true model's surface samples, (parts, points_per_part, 3) in LDU, and each part's
    samples in its own frame (to be moved to a predicted pose of that part)."""
    k = points_per_part
    gt = truth.surface_points(k, seed).reshape(len(truth.placements), k, 3)
    local = [
        (pts - p.pose.translation_ldu()) @ p.pose.rotation()
        for pts, p in zip(gt, truth.placements, strict=True)
    ]
    return gt, local


def manual_chamfer(
    truth: Assembly, shapes: Mapping[str, Assembly], points_per_part: int, seed: int
) -> dict[str, float]:
    """Chamfer distance (x 1e5) of each predicted shape of one manual to its true model.

    The ground truth is sampled with ``Assembly.surface_points(points_per_part, seed)``; part i
    of a predicted shape (same type as true part i) reuses true part i's samples moved to its
    predicted pose, and a part at exactly its true pose contributes the true points bit for bit
    (those points are each other's nearest neighbour, at distance 0, and are not searched).
    Predicted parts beyond the truth's count are ignored; a shape with no parts, or an empty
    truth, gives NaN. Shapes with equal placements share one computation.
    """
    gt, local = true_samples(truth, points_per_part, seed)
    scale = np.asarray(CD_NORMALISER_LDU)
    gt_norm = gt.reshape(-1, 3) / scale
    gt_tree: list = []  # built on first need, then shared by every shape
    done: list[tuple[list[Placement], float]] = []
    out: dict[str, float] = {}
    for name, shape in shapes.items():
        value = next((v for placed, v in done if placed == shape.placements), None)
        if value is None:
            value = _shape_cd(gt, local, gt_norm, gt_tree, truth.placements, shape.placements)
            done.append((list(shape.placements), value))
        out[name] = value
    return out


def _shape_cd(
    gt: np.ndarray,
    local: list[np.ndarray],
    gt_norm: np.ndarray,
    gt_tree: list,
    truth: list[Placement],
    predicted: list[Placement],
) -> float:
    """CD of one predicted shape; parts at exactly their true pose share the true samples."""
    from benchmark.nearest import PointTree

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
    if not gt_tree:
        gt_tree.append(PointTree.build(gt_norm))
    pred_norm = pred / np.asarray(CD_NORMALISER_LDU)
    return _normalised_cd(gt_norm, pred_norm, np.repeat(twin_gt, k), np.repeat(same, k), gt_tree[0])


def _normalised_cd(
    pa: np.ndarray, pb: np.ndarray, twin_a: np.ndarray, twin_b: np.ndarray, tree_a
) -> float:
    """CD (x 1e5) of normalised clouds; ``twin_a[i]`` promises ``pa[i]`` also occurs in ``pb``
    bit for bit (and ``twin_b`` the same for ``pb``), so its distance is 0 and not searched."""
    from benchmark.nearest import PointTree

    tree_a = PointTree.build(pa) if tree_a is None else tree_a
    tree_b = PointTree.build(pb)
    # each side is searched in its own tree's order: neighbouring queries, neighbouring answers
    ask_a = tree_a.index[~twin_a[tree_a.index]]
    ask_b = tree_b.index[~twin_b[tree_b.index]]
    # sqrt then square: the very floats the scipy-based version summed, so results do not move
    d_ab = np.sqrt(tree_b.sq_distances(pa, ask_a))
    d_ba = np.sqrt(tree_a.sq_distances(pb, ask_b))
    return float((np.mean(d_ab**2) + np.mean(d_ba**2)) * CD_SCALE)

"""Chamfer distance: the fast exact computation against a brute-force one, and hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmark.chamfer import CD_NORMALISER_LDU, CD_SCALE, chamfer_distance, manual_chamfer
from benchmark.nearest import PointTree
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.parts import default_catalog

K = 200  # points per part: small enough for a full pairwise distance matrix


def brute_sq(data: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Squared distance of each query to its nearest data point, from all pairwise distances."""
    diff = queries[:, None, :] - data[None, :, :]
    return (diff**2).sum(axis=-1).min(axis=1)


def brute_cd(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.asarray(CD_NORMALISER_LDU)
    pa, pb = a / scale, b / scale
    return float((brute_sq(pb, pa).mean() + brute_sq(pa, pb).mean()) * CD_SCALE)


# ----------------------------------------------------------------------------- PointTree


@pytest.mark.parametrize("leaf_size", [1, 4, 16])
def test_tree_matches_brute_force(leaf_size: int) -> None:
    rng = np.random.default_rng(leaf_size)
    # clustered data (like part surfaces) and queries near, inside and far from it
    data = np.concatenate([rng.normal(c, 0.3, size=(150, 3)) for c in rng.uniform(-5, 5, (6, 3))])
    queries = np.concatenate([rng.uniform(-20, 20, (200, 3)), data[:50] + 1e-9, data[50:60]])
    tree = PointTree.build(data, leaf_size)
    got = tree.sq_distances(queries)
    want = brute_sq(data, queries)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    assert np.all(got[-10:] == 0.0)  # points of the data set are at distance 0


def test_tree_degenerate_inputs() -> None:
    same = np.ones((100, 3))
    assert np.all(PointTree.build(same, 4).sq_distances(np.zeros((3, 3))) == 3.0)
    line = np.zeros((64, 3))
    line[:, 1] = np.arange(64) * 1e-300  # extents that halve to nothing
    q = np.array([[1.0, 0.5e-300, 0.0], [0.0, 70e-300, 0.0]])
    np.testing.assert_array_equal(PointTree.build(line, 2).sq_distances(q), brute_sq(line, q))
    one = PointTree.build(np.array([[1.0, 2.0, 3.0]]))
    assert one.sq_distances(np.array([[1.0, 2.0, 5.0]]))[0] == 4.0


def test_tree_visits_only_listed_rows_in_any_order() -> None:
    rng = np.random.default_rng(3)
    data, queries = rng.normal(size=(300, 3)), rng.normal(size=(40, 3)) * 3
    tree = PointTree.build(data)
    visit = np.array([7, 3, 39, 0])
    got = tree.sq_distances(queries, visit)
    np.testing.assert_allclose(got[visit], brute_sq(data, queries[visit]), rtol=1e-12)
    assert np.count_nonzero(got) == 4
    backwards = tree.sq_distances(queries, np.arange(40)[::-1])
    np.testing.assert_array_equal(backwards, tree.sq_distances(queries))


def test_tree_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        PointTree.build(np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        PointTree.build(np.zeros((4, 2)))
    tree = PointTree.build(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="outside"):
        tree.sq_distances(np.zeros((2, 3)), np.array([2]))


# ----------------------------------------------------------------------------- chamfer_distance


def test_chamfer_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(-300, 300, size=(700, 3))
    b = np.concatenate([a[:300], rng.normal(0, 80, size=(250, 3)), a[:20] + [40, 0, 0]])
    assert chamfer_distance(a, b) == pytest.approx(brute_cd(a, b), rel=1e-9)
    assert chamfer_distance(b, a) == pytest.approx(brute_cd(a, b), rel=1e-9)


def test_chamfer_identical_is_zero() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(-200, 200, size=(500, 3))
    assert chamfer_distance(pts, pts) == 0.0
    assert chamfer_distance(pts, pts[::-1].copy()) == 0.0


def test_chamfer_shifted_pair_hand_value() -> None:
    a = np.array([[0.0, 0.0, 0.0], [130.0, 0.0, 0.0]])
    # y is divided by 520: a 52 LDU shift is 0.1, squared 0.01, both directions -> 0.02 * 1e5.
    assert chamfer_distance(a, a + [0.0, 52.0, 0.0]) == pytest.approx(2000.0)
    # x is divided by 1300: the same 52 LDU is 0.04, squared 0.0016 -> 0.0032 * 1e5.
    assert chamfer_distance(a[:1], a[:1] + [52.0, 0.0, 0.0]) == pytest.approx(320.0)


def test_chamfer_uses_means_so_sizes_may_differ() -> None:
    a = np.array([[0.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 0.0], [13.0, 0.0, 0.0]])
    # a->b: 0; b->a: mean(0, 0.01**2) = 5e-5 -> 5.0 after x 1e5; symmetric.
    assert chamfer_distance(a, b) == pytest.approx(5.0)
    assert chamfer_distance(b, a) == pytest.approx(5.0)


def test_chamfer_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="empty"):
        chamfer_distance(np.zeros((0, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="shape"):
        chamfer_distance(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        chamfer_distance(np.full((1, 3), np.nan), np.zeros((4, 3)))


# ----------------------------------------------------------------------------- manual_chamfer

TRUTH = [
    Placement("3001", Pose(0, 0, 0, 0), 4),
    Placement("3003", Pose(3, 0, 0, 1), 1),
    Placement("3001", Pose(0, 3, 0, 1), 14),
    Placement("3005", Pose(-2, 3, 1, 0), 2),
    Placement("3003", Pose(1, 6, 1, 0), 1),
]


def shape(placements: list[Placement]) -> Assembly:
    return Assembly.from_placements(placements, default_catalog(), check=False)


def moved(i: int, pose: Pose) -> list[Placement]:
    out = list(TRUTH)
    out[i] = Placement(TRUTH[i].part_id, pose, TRUTH[i].color)
    return out


def definition_cd(truth: list[Placement], predicted: list[Placement], seed: int) -> float:
    """The CD by its definition: true samples, part i's samples moved to predicted pose i
    (kept bit for bit where the pose is the true one), all pairwise distances."""
    gt = shape(truth).surface_points(K, seed).reshape(len(truth), K, 3)
    pred = []
    for pts, t, p in zip(gt, truth, predicted, strict=False):
        if t.pose == p.pose:
            pred.append(pts)
        else:
            local = (pts - t.pose.translation_ldu()) @ t.pose.rotation()
            pred.append(local @ p.pose.rotation().T + p.pose.translation_ldu())
    return brute_cd(gt.reshape(-1, 3), np.concatenate(pred))


def test_manual_chamfer_matches_brute_force_on_mixed_shapes() -> None:
    swapped = moved(4, Pose(3, 0, 0, 1))  # a 2x2 brick moved onto the other 2x2's place
    turned = moved(2, Pose(0, 3, 0, 0))
    far = moved(3, Pose(-30, 20, 25, 3))
    mixed = [swapped[0], turned[1], turned[2], far[3], swapped[4]]
    shapes = {
        "swapped": shape(swapped),
        "turned": shape(turned),
        "far": shape(far),
        "mixed": shape(mixed),
        "short": shape(mixed[:3]),
    }
    got = manual_chamfer(shape(TRUTH), shapes, K, seed=7)
    assert list(got) == list(shapes)
    for name, s in shapes.items():
        want = definition_cd(TRUTH, s.placements, seed=7)
        assert got[name] == pytest.approx(want, rel=1e-9), name
        assert got[name] > 0
    assert got["far"] > got["turned"]


def test_manual_chamfer_perfect_shared_and_empty() -> None:
    perfect = shape(TRUTH)
    got = manual_chamfer(
        shape(TRUTH), {"a": perfect, "b": shape(moved(0, Pose(1, 0, 0, 0))), "c": perfect}, K, 0
    )
    assert got["a"] == 0.0 and got["c"] == 0.0  # every part at its true pose: identical points
    assert got["b"] == pytest.approx(definition_cd(TRUTH, moved(0, Pose(1, 0, 0, 0)), 0), rel=1e-9)
    empty = manual_chamfer(shape(TRUTH), {"x": shape([])}, K, 0)
    assert math.isnan(empty["x"])
    assert math.isnan(manual_chamfer(shape([]), {"x": perfect}, K, 0)["x"])


def test_manual_chamfer_depends_on_the_seed_not_the_shape_order() -> None:
    s = {"p": shape(moved(1, Pose(4, 0, 0, 1))), "q": shape(moved(3, Pose(-2, 4, 1, 0)))}
    one = manual_chamfer(shape(TRUTH), s, K, 1)
    other = manual_chamfer(shape(TRUTH), dict(reversed(list(s.items()))), K, 1)
    assert one == other
    assert manual_chamfer(shape(TRUTH), s, K, 2) != one

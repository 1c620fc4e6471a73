"""Exact nearest-neighbour distances in 3-D: a k-d tree with tight node boxes
(docs/reference/protocol.md, "Chamfer distance").

The Chamfer distance of the benchmark queries millions of surface samples whose nearest
neighbour is often far away (a misplaced part floats off the model). A k-d tree that prunes with
its split planes (scipy's ``cKDTree``) then visits every cell that reaches into the empty space
towards the query; pruning with each node's *tight* bounding box visits only the cells near the
surface. Queries are answered in a caller-chosen, spatially coherent order, and each one starts
from the distance to the previous query's neighbour, so the first bound is already tight.

Exactness: a squared distance is computed as ``(dx*dx + dy*dy) + dz*dz`` in float64, the same
value scipy's tree computes, and a box is skipped only when its (monotonically rounded) squared
distance is at least the best found, so no closer point can be inside it. The minimum found is
therefore the same float a brute-force scan returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: Points per leaf; 16 measured fastest for surface samples of LEGO parts (10,000 per part).
LEAF_SIZE = 16

_MAX_DEPTH = 512


@dataclass(frozen=True)
class PointTree:
    """A k-d tree over (N, 3) float64 points: the points in tree order and the node arrays."""

    points: np.ndarray  # (N, 3), in tree order (each leaf's points are contiguous)
    index: np.ndarray  # (N,) original row of each tree-order point: a spatially coherent order
    box: np.ndarray  # (nodes, 6) tight box of each node's points: low x, y, z, high x, y, z
    node: np.ndarray  # (nodes, 3) first child (the second is next; -1: a leaf), first point,
    #                   one past the last point (tree order); packed with box for the cache
    depth: int

    @classmethod
    def build(cls, points: np.ndarray, leaf_size: int = LEAF_SIZE) -> PointTree:
        """Tree over ``points`` (at least one finite (N, 3) row); splits the widest side in two."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
            raise ValueError(f"PointTree needs a non-empty (N, 3) array, got shape {pts.shape}")
        if leaf_size < 1:
            raise ValueError(f"leaf size must be at least 1, got {leaf_size}")
        return cls(*_build(pts, leaf_size, _MAX_DEPTH))

    def sq_distances(self, queries: np.ndarray, visit: np.ndarray | None = None) -> np.ndarray:
        """Squared distance from each query row to its nearest tree point (exact).

        Only the rows listed in ``visit`` are searched, in that order (a spatially coherent
        order, such as another tree's ``index``, is fastest); the other entries are 0.
        """
        q = np.ascontiguousarray(queries, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 3:
            raise ValueError(f"queries must have shape (M, 3), got {q.shape}")
        rows = np.arange(len(q)) if visit is None else np.asarray(visit, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= len(q)):
            raise ValueError("visit lists a row outside the queries")
        return _query(self.points, self.box, self.node, self.depth, q, rows)


@njit(cache=True)
def _build(pts, leaf_size, max_depth):  # pragma: no cover - compiled
    n = pts.shape[0]
    w = pts.copy()
    perm = np.arange(n)
    cap = 2 * (n // max(leaf_size // 2, 1)) + 3
    box = np.empty((cap, 6))
    info = np.full((cap, 3), -1, np.int64)  # child, start, end
    level = np.zeros(cap, np.int64)
    stack = np.empty(max_depth + 2, np.int64)
    nodes = 1
    info[0, 1] = 0
    info[0, 2] = n
    stack[0] = 0
    sp = 1
    depth = 0
    while sp > 0:
        sp -= 1
        node = stack[sp]
        s = info[node, 1]
        e = info[node, 2]
        depth = max(depth, level[node])
        for d in range(3):
            box[node, d] = np.inf
            box[node, d + 3] = -np.inf
        for i in range(s, e):
            for d in range(3):
                v = w[i, d]
                if v < box[node, d]:
                    box[node, d] = v
                if v > box[node, d + 3]:
                    box[node, d + 3] = v
        if e - s <= leaf_size or level[node] >= max_depth or nodes + 2 > cap:
            continue
        dim = 0
        width = box[node, 3] - box[node, 0]
        for d in range(1, 3):
            if box[node, d + 3] - box[node, d] > width:
                width = box[node, d + 3] - box[node, d]
                dim = d
        if not width > 0.0:
            continue  # all points equal: one leaf
        mid = box[node, dim] + 0.5 * width
        i = s
        j = e - 1
        while i <= j:
            if w[i, dim] <= mid:
                i += 1
            else:
                for d in range(3):
                    t = w[i, d]
                    w[i, d] = w[j, d]
                    w[j, d] = t
                t2 = perm[i]
                perm[i] = perm[j]
                perm[j] = t2
                j -= 1
        if i == s or i == e:
            continue  # the midpoint rounded onto an end: keep the node as a leaf
        left = nodes
        nodes += 2
        info[node, 0] = left
        info[left, 1] = s
        info[left, 2] = i
        info[left + 1, 1] = i
        info[left + 1, 2] = e
        level[left] = level[node] + 1
        level[left + 1] = level[node] + 1
        stack[sp] = left
        stack[sp + 1] = left + 1
        sp += 2
    return (
        w,
        perm,
        box[:nodes].copy(),
        info[:nodes].copy(),
        depth,
    )


@njit(inline="always")
def _box_sq(q0, q1, q2, box, node):  # pragma: no cover - compiled
    s = 0.0
    g = box[node, 0] - q0
    if g <= 0.0:
        g = q0 - box[node, 3]
    if g > 0.0:
        s += g * g
    g = box[node, 1] - q1
    if g <= 0.0:
        g = q1 - box[node, 4]
    if g > 0.0:
        s += g * g
    g = box[node, 2] - q2
    if g <= 0.0:
        g = q2 - box[node, 5]
    if g > 0.0:
        s += g * g
    return s


@njit(cache=True)
def _query(pts, box, info, depth, queries, rows):  # pragma: no cover - compiled
    out = np.zeros(queries.shape[0])
    stack = np.empty(depth + 2, np.int64)
    prev = -1
    for k in range(rows.shape[0]):
        r = rows[k]
        q0 = queries[r, 0]
        q1 = queries[r, 1]
        q2 = queries[r, 2]
        best = np.inf
        found = -1
        if prev >= 0:  # the previous query's neighbour gives a tight first bound
            a = q0 - pts[prev, 0]
            b = q1 - pts[prev, 1]
            c = q2 - pts[prev, 2]
            best = a * a + b * b + c * c
            found = prev
        stack[0] = 0
        sp = 1
        while sp > 0:
            sp -= 1
            node = stack[sp]
            if _box_sq(q0, q1, q2, box, node) >= best:
                continue
            left = info[node, 0]
            if left < 0:
                for i in range(info[node, 1], info[node, 2]):
                    a = q0 - pts[i, 0]
                    b = q1 - pts[i, 1]
                    c = q2 - pts[i, 2]
                    d2 = a * a + b * b + c * c
                    if d2 < best:
                        best = d2
                        found = i
            else:  # nearer child on top of the stack, so it is searched first
                dl = _box_sq(q0, q1, q2, box, left)
                dr = _box_sq(q0, q1, q2, box, left + 1)
                if dl <= dr:
                    if dr < best:
                        stack[sp] = left + 1
                        sp += 1
                    if dl < best:
                        stack[sp] = left
                        sp += 1
                else:
                    if dl < best:
                        stack[sp] = left
                        sp += 1
                    if dr < best:
                        stack[sp] = left + 1
                        sp += 1
        out[r] = best
        prev = found
    return out

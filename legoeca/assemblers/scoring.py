"""Score candidate placements against evidence, all candidates of one yaw at once.

Evidence is a flat table: for surface points, one row of pixels per brightness level
(`Evidence.score_table`), computed where it is first read. A candidate's score is the sum of the
evidence under its template's projected points, counting only points that the shape so far
does not hide (depth test against the working depth map); points that fall outside the
image count as contradicting evidence (-1).

Tables and depth maps are padded: a border of one pixel (evidence -1, depth 0, see `pad`)
lies around the working image, and a point outside the image reads the border, so no
inside-the-image mask is needed. Flat pixel indices are indices of the padded image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .table import ScoreTable
from .templates import HALF_UNITS_LDU, Projection


@dataclass(frozen=True)
class Footprint:
    """Where a placed part shows in the working image: flat pixel indices, depths and the
    evidence of each visible surface point."""

    pixels: np.ndarray  # (K,) int
    depth: np.ndarray  # (K,) float32
    values: np.ndarray  # (K,) float32


def pad(maps: np.ndarray, value: float) -> np.ndarray:
    """(..., h, w) maps with a one-pixel border of `value`, as (..., (h + 2) * (w + 2))."""
    width = [(0, 0)] * (maps.ndim - 2) + [(1, 1), (1, 1)]
    out = np.pad(maps, width, constant_values=value)
    return out.reshape(*maps.shape[:-2], -1)


def _project(
    points: np.ndarray,
    poses: np.ndarray,
    proj: Projection,
    shape: tuple[int, int],
    inside: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Flat padded pixel index (C, N), depth (C, N) and, if `inside`, the inside-the-image
    mask (C, N) of every point; `shape` is the padded (h + 2, w + 2). A point outside the
    image lands on the border."""
    h, w = shape[0] - 2, shape[1] - 2
    t = poses[:, :3].astype(np.float64) * HALF_UNITS_LDU
    uv = proj.pixels(points)
    shift = t @ proj.a.T
    cols = np.floor(uv[None, :, 0] + shift[:, None, 0])
    rows = np.floor(uv[None, :, 1] + shift[:, None, 1])
    np.clip(cols, -1, w, out=cols)
    np.clip(rows, -1, h, out=rows)
    mask = ((cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)) if inside else None
    rows += 1
    rows *= w + 2
    rows += cols + 1
    flat = rows.astype(np.int64)
    depth = (proj.depth(points)[None, :] + (t @ proj.a_depth)[:, None]).astype(np.float32)
    return flat, depth, mask


def _visible(flat: np.ndarray, depth: np.ndarray, depth_map: np.ndarray, tol: float) -> np.ndarray:
    """Whether each point is in front of (or level with) what the shape so far shows (always
    on the border, where the depth map is 0)."""
    scene = depth_map.ravel()[flat]
    return (scene == 0) | (depth <= scene + np.float32(tol))


def score_points(
    points: np.ndarray,
    rows: np.ndarray,
    poses: np.ndarray,
    table: ScoreTable,
    depth_map: np.ndarray,
    proj: Projection,
    tol: float,
    chunk: int = 1024,
) -> np.ndarray:
    """Evidence summed (C,) under `points` placed at each pose row (hx, y, hz, yaw); point i
    reads row `rows[i]` of the padded evidence `table` (L, (h + 2) * (w + 2)); `depth_map` is
    padded (h + 2, w + 2).

    The projection, look-up and depth test of every (pose, point) pair run in one compiled
    loop (`_visible_evidence`, the same float64 and float32 arithmetic as `_project` and
    `_visible`), which leaves the pairs whose table entry is not computed yet for later; the
    table computes those entries and they are read in. The sum per pose is numpy's own, so
    scores are the same to the bit."""
    out = np.zeros(len(poses), np.float32)
    if not len(points):
        return out
    h, w = depth_map.shape[0] - 2, depth_map.shape[1] - 2
    uv = proj.pixels(points)
    point_depth = proj.depth(points)
    offset = np.asarray(rows, np.int64) * table.values.shape[1]
    flat_depth, values, done = depth_map.ravel(), table.values.ravel(), table.done.ravel()
    for s in range(0, len(poses), chunk):
        t = poses[s : s + chunk, :3].astype(np.float64) * HALF_UNITS_LDU
        shift = t @ proj.a.T
        pose_depth = t @ proj.a_depth
        e, later, entries, missing = _visible_evidence(
            uv, point_depth, shift, pose_depth, offset, flat_depth, values, done, h, w, tol
        )
        table.fill(missing)
        e.ravel()[later] = values[entries]
        out[s : s + chunk] = e.sum(axis=1)
    return out


@numba.njit(cache=True, nogil=True)
def _visible_evidence(
    uv, point_depth, shift, pose_depth, offset, depth_map, table, done, h, w, tol
):  # pragma: no cover - compiled
    """(C, N) float32: the evidence under point n at pose c where the point shows (in front of
    or level with the shape so far, or on the border), else 0; where the table entry is not
    computed yet, the pair's flat position and entry are listed instead (`later`, `entries`),
    with the distinct such entries (`missing`, marked queued, 2, in `done`)."""
    n_poses, n_points = shift.shape[0], uv.shape[0]
    out = np.empty((n_poses, n_points), np.float32)
    later = np.empty(n_poses * n_points, np.int64)
    entries = np.empty(n_poses * n_points, np.int64)
    missing = np.empty(n_poses * n_points, np.int64)
    k = m = 0
    tol32 = np.float32(tol)
    for c in range(n_poses):
        su, sv = shift[c, 0], shift[c, 1]
        for n in range(n_points):
            col = min(max(np.floor(uv[n, 0] + su), -1.0), float(w))
            row = min(max(np.floor(uv[n, 1] + sv), -1.0), float(h))
            flat = np.int64((row + 1.0) * (w + 2) + (col + 1.0))
            scene = depth_map[flat]
            depth = np.float32(point_depth[n] + pose_depth[c])
            if scene == 0 or depth <= scene + tol32:
                e = flat + offset[n]
                if done[e] == 1:
                    out[c, n] = table[e]
                else:
                    if done[e] == 0:
                        done[e] = 2
                        missing[m] = e
                        m += 1
                    later[k] = c * n_points + n
                    entries[k] = e
                    k += 1
            else:
                out[c, n] = 0.0
    return out, later[:k], entries[:k], missing[:m]


def pixel_boxes(
    points: np.ndarray, poses: np.ndarray, proj: Projection, shape: tuple[int, int]
) -> np.ndarray:
    """(C, 4) int64: the padded rows lo..hi and columns lo..hi (inclusive) that the points read
    at each pose, exactly as scoring projects them: the floor of a sum is monotone in each
    term, so the extreme points give the extreme pixels. `shape` is the padded (h + 2, w + 2)."""
    h, w = shape[0] - 2, shape[1] - 2
    if not len(points):  # reads nothing: a box no pixel is in
        return np.tile(np.array([0, -1, 0, -1], np.int64), (len(poses), 1))
    uv = proj.pixels(points)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    ends = np.array([lo[1], hi[1], lo[0], hi[0]])
    shift = (poses[:, :3].astype(np.float64) * HALF_UNITS_LDU) @ proj.a.T
    box = np.floor(ends + shift[:, [1, 1, 0, 0]])
    return (np.clip(box, -1, np.array([h, h, w, w])) + 1).astype(np.int64)


def footprint(
    points: np.ndarray,
    rows: np.ndarray,
    pose: np.ndarray,
    table: ScoreTable,
    depth_map: np.ndarray,
    proj: Projection,
    tol: float,
) -> Footprint:
    """The visible projected points of one placed pose (hx, y, hz, yaw) and their evidence."""
    flat, depth, inside = _project(points, pose[None, :], proj, depth_map.shape, True)
    keep = inside[0] & _visible(flat, depth, depth_map, tol)[0]
    px = flat[0][keep]
    values = table.read(np.asarray(rows, np.int64)[keep] * table.values.shape[1] + px)
    return Footprint(px, depth[0][keep], values)

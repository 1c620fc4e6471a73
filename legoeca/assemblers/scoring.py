"""Score candidate placements against an evidence map, all candidates of one yaw at once.

A candidate's score is the sum of the evidence under its template's projected points, counting
only points that the shape so far does not hide (depth test against the working depth map).
Points that fall outside the image count as contradicting evidence (-1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .templates import HALF_UNITS_LDU, Projection, Template


@dataclass(frozen=True)
class Footprint:
    """Where a placed part shows in the working image: flat pixel indices and their depths."""

    pixels: np.ndarray  # (K,) int, flat indices of visible points
    depth: np.ndarray  # (K,) float32


def _project(template: Template, poses: np.ndarray, proj: Projection,
             shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat pixel index (C, N), inside-image mask (C, N) and depth (C, N) of every point."""
    h, w = shape
    t = poses[:, :3].astype(np.float64) * HALF_UNITS_LDU
    uv = proj.pixels(template.points)
    shift = t @ proj.a.T
    cols = np.floor(uv[None, :, 0] + shift[:, None, 0]).astype(np.int32)
    rows = np.floor(uv[None, :, 1] + shift[:, None, 1]).astype(np.int32)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    flat = np.clip(rows, 0, h - 1) * w + np.clip(cols, 0, w - 1)
    depth = (proj.depth(template.points)[None, :] + (t @ proj.a_depth)[:, None]).astype(
        np.float32)
    return flat, inside, depth


def _visible(flat: np.ndarray, depth: np.ndarray, depth_map: np.ndarray,
             tol: float) -> np.ndarray:
    """Whether each point is in front of (or level with) what the shape so far shows."""
    scene = depth_map.ravel()[flat]
    return (scene == 0) | (depth <= scene + np.float32(tol))


def score_candidates(template: Template, poses: np.ndarray, evidence: np.ndarray,
                     depth_map: np.ndarray, proj: Projection, tol: float,
                     chunk: int = 2048) -> np.ndarray:
    """Evidence score (C,) of each pose row (hx, y, hz, yaw) for this template."""
    out = np.empty(len(poses), np.float32)
    ev = evidence.ravel()
    for s in range(0, len(poses), chunk):
        flat, inside, depth = _project(template, poses[s:s + chunk], proj, evidence.shape)
        e = np.where(inside, ev[flat], np.float32(-1.0))
        vis = _visible(flat, depth, depth_map, tol) | ~inside
        out[s:s + chunk] = np.where(vis, e, np.float32(0.0)).sum(axis=1)
    return out


def footprint(template: Template, pose: np.ndarray, depth_map: np.ndarray, proj: Projection,
              tol: float) -> Footprint:
    """The visible projected points of one placed pose (hx, y, hz, yaw)."""
    flat, inside, depth = _project(template, pose[None, :], proj, depth_map.shape)
    keep = inside[0] & _visible(flat, depth, depth_map, tol)[0]
    return Footprint(flat[0][keep], depth[0][keep])

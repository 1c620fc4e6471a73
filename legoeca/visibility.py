"""How much of a part the manual's camera sees: a coarse z-buffer over occupancy voxels.

Orthographic occlusion depends only on the view direction, not on framing, so the generator
can check visibility before the manual's camera is fitted to the finished model.
"""

from __future__ import annotations

import numpy as np

from .assembly import GRID_ORIGIN, VOXEL_LDU
from .camera import Camera

CELL_LDU = 12.0  # image-plane bin: larger than a voxel's projection, so surfaces have no holes


def view_basis(elevation: float, azimuth: float) -> np.ndarray:
    """Rows: the camera's right, up and back axes in world coordinates."""
    pose = Camera((0.0, 0.0, 0.0), 1.0, elevation, azimuth).pose()
    return pose[:3, :3].T


def visible_shares(
    occupied: np.ndarray, groups: list[np.ndarray], basis: np.ndarray
) -> list[float]:
    """For each group of grid voxels (each also in `occupied`), the share of its image-plane
    bins where it is the nearest thing to the camera."""
    if not groups:
        return []
    world = (occupied.astype(np.float64) - GRID_ORIGIN + 0.5) * VOXEL_LDU
    proj = world @ basis.T
    cells = np.floor(proj[:, :2] / CELL_LDU).astype(np.int64)
    depth = -proj[:, 2]
    lo = cells.min(0)
    span = cells.max(0) - lo + 1
    keys = (cells[:, 0] - lo[0]) * span[1] + (cells[:, 1] - lo[1])
    front = np.full(int(span[0] * span[1]), np.inf)
    np.minimum.at(front, keys, depth)
    shares = []
    for g in groups:
        gw = (g.astype(np.float64) - GRID_ORIGIN + 0.5) * VOXEL_LDU @ basis.T
        gc = np.floor(gw[:, :2] / CELL_LDU).astype(np.int64)
        gk = (gc[:, 0] - lo[0]) * span[1] + (gc[:, 1] - lo[1])
        gd = -gw[:, 2]
        own = np.full(front.shape, np.inf)
        np.minimum.at(own, gk, gd)
        bins = np.unique(gk)
        shares.append(float(np.mean(own[bins] <= front[bins] + 1e-6)) if len(bins) else 0.0)
    return shares

"""Voxel networks: a shape feature volume, its projection into the image, part-type codes.

The projection is the camera's: each cell of the (pooled) occupancy grid has a precomputed
pixel index (`-1` when it falls outside the view); an image pixel takes, per channel, the
maximum feature of the occupied cells that project onto it (zero where none do).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import ConvBnRelu


class ShapeEncoder(nn.Module):
    """3-D conv-BN-ReLU layers at full resolution: (B, D, D, D) occupancy -> (B, C, D, D, D)."""

    def __init__(self, channels: int, layers: int) -> None:
        super().__init__()
        mods, cin = [], 1
        for _ in range(layers):
            mods.append(ConvBnRelu(cin, channels, dims=3))
            cin = channels
        self.body = nn.Sequential(*mods)

    def forward(self, occupancy: torch.Tensor) -> torch.Tensor:
        return self.body(occupancy[:, None].float())


def project_to_image(
    features: torch.Tensor, occupancy: torch.Tensor, pixel_index: torch.Tensor, side: int
) -> torch.Tensor:
    """(B, C, D, D, D) cell features -> (B, C, side, side): per pixel the max over the occupied
    cells whose centre projects there (`pixel_index` (B, D³) into side x side, -1 outside)."""
    b, c = features.shape[:2]
    src = (features * occupancy[:, None].to(features.dtype)).reshape(b, c, -1)
    idx = pixel_index.clone()
    idx[idx < 0] = side * side  # one spare slot collects the cells outside the view
    out = src.new_zeros(b, c, side * side + 1)
    out = out.scatter_reduce(2, idx[:, None, :].expand(-1, c, -1), src, "amax", include_self=True)
    return out[:, :, :-1].reshape(b, c, side, side)


class VoxelCodeEncoder(nn.Module):
    """A part's voxel grid (N, S, S, S) -> one `out_dim` vector: strided 3-D convs, avg-pool."""

    def __init__(self, widths: tuple[int, ...] | list[int], out_dim: int) -> None:
        super().__init__()
        mods, cin = [], 1
        for w in widths:
            mods.append(ConvBnRelu(cin, w, stride=2, dims=3))
            cin = w
        self.body = nn.Sequential(*mods)
        self.fc = nn.Linear(cin, out_dim)

    def forward(self, voxels: torch.Tensor) -> torch.Tensor:
        x = self.body(voxels[:, None].float())
        return self.fc(F.adaptive_avg_pool3d(x, 1).flatten(1))

"""The shape-conditioned stacked hourglass (MEPNet's backbone; docs/models/scanet.md).

Input: an image with the projected shape features concatenated as extra channels, and one
code vector per example (the step's part types) joined at every hourglass bottleneck.
Output: features at stride 4.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import ConvBnRelu, Residual


class _Bottleneck(nn.Module):
    """The innermost level: the code is broadcast, concatenated and fused by a 1x1 conv."""

    def __init__(self, dim: int, code_dim: int) -> None:
        super().__init__()
        self.fuse = ConvBnRelu(dim + code_dim, dim, k=1)
        self.res = Residual(dim, dim)

    def forward(self, x: torch.Tensor, code: torch.Tensor) -> torch.Tensor:
        c = code[:, :, None, None].expand(-1, -1, x.shape[2], x.shape[3])
        return self.res(self.fuse(torch.cat([x, c], dim=1)))


class _Level(nn.Module):
    """One hourglass level: a skip branch at this scale plus a half-scale branch."""

    def __init__(self, dims: Sequence[int], code_dim: int) -> None:
        super().__init__()
        d0, d1 = dims[0], dims[1]
        self.up = Residual(d0, d0)
        self.down = Residual(d0, d1, stride=2)
        self.inner = _Level(dims[1:], code_dim) if len(dims) > 2 else _Bottleneck(d1, code_dim)
        self.back = Residual(d1, d0)

    def forward(self, x: torch.Tensor, code: torch.Tensor) -> torch.Tensor:
        low = self.back(self.inner(self.down(x), code))
        return self.up(x) + F.interpolate(low, size=x.shape[2:], mode="nearest")


class ShapeConditionedHourglass(nn.Module):
    """`stacks` hourglasses over `dims` (one per level); stride-4 output of `out_dim`."""

    def __init__(
        self,
        in_channels: int,
        dims: Sequence[int],
        code_dim: int,
        out_dim: int,
        stacks: int = 2,
        stem: int = 128,
    ) -> None:
        super().__init__()
        d0 = dims[0]
        self.stem = nn.Sequential(
            ConvBnRelu(in_channels, stem, k=7, stride=2), Residual(stem, d0, stride=2)
        )
        self.glasses = nn.ModuleList(_Level(dims, code_dim) for _ in range(stacks))
        self.after = nn.ModuleList(ConvBnRelu(d0, d0) for _ in range(stacks))
        self.merge_in = nn.ModuleList(
            nn.Sequential(nn.Conv2d(d0, d0, 1, bias=False), nn.BatchNorm2d(d0))
            for _ in range(stacks - 1)
        )
        self.merge_out = nn.ModuleList(
            nn.Sequential(nn.Conv2d(d0, d0, 1, bias=False), nn.BatchNorm2d(d0))
            for _ in range(stacks - 1)
        )
        self.between = nn.ModuleList(Residual(d0, d0) for _ in range(stacks - 1))
        self.out = nn.Conv2d(d0, out_dim, 1)
        self.min_side = 4 * 2 ** (len(dims) - 1)

    def forward(self, image: torch.Tensor, code: torch.Tensor) -> torch.Tensor:
        if image.shape[2] % self.min_side or image.shape[3] % self.min_side:
            raise ValueError(f"image sides must be multiples of {self.min_side}: {image.shape}")
        x = self.stem(image)
        y = x
        for i, glass in enumerate(self.glasses):
            y = self.after[i](glass(x, code))
            if i < len(self.glasses) - 1:
                x = self.between[i](torch.relu(self.merge_in[i](x) + self.merge_out[i](y)))
        return self.out(y)

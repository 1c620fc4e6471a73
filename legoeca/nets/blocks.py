"""Small convolution blocks: conv-BatchNorm-ReLU and the residual block of the hourglass."""

from __future__ import annotations

import torch
from torch import nn


class ConvBnRelu(nn.Sequential):
    """k x k convolution, BatchNorm, ReLU (2-D, or 3-D with `dims=3`)."""

    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1, dims: int = 2) -> None:
        conv = nn.Conv2d if dims == 2 else nn.Conv3d
        norm = nn.BatchNorm2d if dims == 2 else nn.BatchNorm3d
        super().__init__(
            conv(cin, cout, k, stride=stride, padding=k // 2, bias=False),
            norm(cout),
            nn.ReLU(inplace=True),
        )


class Residual(nn.Module):
    """Two 3x3 conv-BN layers with an identity (or 1x1 projection) skip, then ReLU."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, padding=1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.skip = (
            nn.Identity()
            if stride == 1 and cin == cout
            else nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout)
            )
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.skip(x))

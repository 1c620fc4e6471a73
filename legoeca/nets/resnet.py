"""A small ResNet image encoder (basic blocks, global average pooling, linear output)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from .blocks import ConvBnRelu, Residual


class SmallResNet(nn.Module):
    """ResNet with `blocks[i]` residual blocks of `widths[i]` channels per stage (stride 2
    between stages) after a stride-2 stem; returns one `out_dim` vector per image."""

    def __init__(self, widths: Sequence[int], blocks: Sequence[int], out_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = [ConvBnRelu(3, widths[0], k=7, stride=2)]
        cin = widths[0]
        for i, (w, n) in enumerate(zip(widths, blocks, strict=True)):
            for j in range(n):
                layers.append(Residual(cin, w, stride=2 if (j == 0 and i > 0) else 1))
                cin = w
        self.body = nn.Sequential(*layers)
        self.fc = nn.Linear(cin, out_dim)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.fc(self.body(images).mean(dim=(2, 3)))

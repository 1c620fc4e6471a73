"""The SCANet network (docs/SCANET.md): backbone, difference extractor, component queries,
DETR-style transformer with padding masked, and the status / rotation / position heads.

`Scanet(config, table)(batch)` returns one dict of logits per decoder layer (the last is the
answer; the others feed the auxiliary losses): `status` (B, P, 4), `rotation` (B, P, 4),
`x`, `y`, `z` (B, P, 130). Padded parts are never encoded, never attended to, and their
rows are meaningless.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from legoeca.nets import (
    Residual,
    ShapeConditionedHourglass,
    ShapeEncoder,
    SmallResNet,
    VoxelCodeEncoder,
    project_to_image,
)

from .config import GRID, ScanetConfig
from .data import PartTable

N_STATUS = 4
N_YAWS = 4


def sine_positions(h: int, w: int, dim: int, device) -> torch.Tensor:
    """DETR's 2-D sine positional encoding, (h * w, dim)."""
    quarter = dim // 4
    freq = 1.0 / (10000 ** (torch.arange(quarter, device=device, dtype=torch.float32) / quarter))
    ys = (torch.arange(h, device=device, dtype=torch.float32) + 0.5) / h * 2 * math.pi
    xs = (torch.arange(w, device=device, dtype=torch.float32) + 0.5) / w * 2 * math.pi
    py = ys[:, None] * freq[None]
    px = xs[:, None] * freq[None]
    pe_y = torch.cat([py.sin(), py.cos()], 1)[:, None, :].expand(h, w, -1)
    pe_x = torch.cat([px.sin(), px.cos()], 1)[None, :, :].expand(h, w, -1)
    return torch.cat([pe_y, pe_x], -1).reshape(h * w, -1)


def _mlp(din: int, dhid: int, dout: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(din, dhid), nn.ReLU(inplace=True), nn.Linear(dhid, dout))


class Scanet(nn.Module):
    """SCANet for one config; `table` gives the part types' voxel grids (a fixed buffer)."""

    def __init__(self, config: ScanetConfig, table: PartTable) -> None:
        super().__init__()
        c = config
        self.config = c
        self.register_buffer("part_grids", torch.from_numpy(table.grids).float(), persistent=False)
        # backbone, shared by the Manual-Shape and Assemble-Shape branches
        self.shape = ShapeEncoder(c.shape_channels, c.shape_layers)
        self.part_codes = VoxelCodeEncoder(c.part_encoder, c.part_code_dim)
        self.backbone = ShapeConditionedHourglass(
            3 + c.shape_channels, c.hourglass, c.part_code_dim, c.feature_dim, c.stacks, c.stem
        )
        self.difference = nn.Sequential(
            Residual(2 * c.feature_dim, c.d_model, stride=2), Residual(c.d_model, c.d_model, 2)
        )
        # component pose encoder
        half = c.d_model // 2
        self.part_voxels = VoxelCodeEncoder(c.part_encoder, half)
        self.pose = _mlp(6, half, half)
        self.crop = SmallResNet(c.resnet_widths, c.resnet_blocks, half)
        # transformer
        self.encoder = nn.ModuleList(
            nn.TransformerEncoderLayer(c.d_model, c.heads, c.ffn, c.dropout, batch_first=True)
            for _ in range(c.encoder_layers)
        )
        self.decoder = nn.ModuleList(
            nn.TransformerDecoderLayer(c.d_model, c.heads, c.ffn, c.dropout, batch_first=True)
            for _ in range(c.decoder_layers)
        )
        self.decoder_norm = nn.LayerNorm(c.d_model)
        # component pose corrector
        self.status_head = _mlp(c.d_model, c.d_model, N_STATUS)
        self.rotation_head = _mlp(c.d_model, c.d_model, N_YAWS)
        self.position_head = _mlp(c.d_model, c.d_model, 3 * GRID)

    # -- pieces ---------------------------------------------------------------------------------
    def _branch(self, image: torch.Tensor, shape: torch.Tensor, batch: dict, code) -> torch.Tensor:
        """One backbone branch: RGB + projected shape features -> stride-4 features."""
        c = self.config
        feats = self.shape(shape)
        side = c.image_size // c.project_stride
        proj = project_to_image(feats, shape, batch["pixel_index"], side)
        proj = F.max_pool2d(proj, 3, stride=1, padding=1)
        proj = F.interpolate(proj, size=image.shape[2:], mode="nearest")
        return self.backbone(torch.cat([image, proj], 1), code)

    def _step_code(self, batch: dict) -> torch.Tensor:
        """The step's part types as one code per example: masked mean of their voxel codes."""
        mask = batch["part_mask"]
        grids = self.part_grids[4 * batch["part_type"][mask]]
        codes = self.part_codes(grids)
        full = codes.new_zeros(*mask.shape, codes.shape[-1])
        full[mask] = codes
        return full.sum(1) / mask.sum(1, keepdim=True).clamp(min=1)

    def _queries(self, batch: dict) -> torch.Tensor:
        """Component features (B, P, d_model); padded rows stay zero and are never encoded."""
        mask = batch["part_mask"]
        grids = self.part_grids[4 * batch["part_type"][mask] + batch["part_yaw"][mask]]
        shape_pose = self.part_voxels(grids) + self.pose(batch["pose6"][mask])
        crops = batch["crops"][mask].float() / 255.0
        feats = torch.cat([shape_pose, self.crop(crops)], -1)
        full = feats.new_zeros(*mask.shape, feats.shape[-1])
        full[mask] = feats
        return full

    # -- forward --------------------------------------------------------------------------------
    def forward(self, batch: dict) -> list[dict]:
        code = self._step_code(batch)
        f_manual = self._branch(
            batch["manual_image"].float() / 255.0, batch["shape_before"], batch, code
        )
        f_assembly = self._branch(
            batch["render"].float() / 255.0, batch["shape_after"], batch, code
        )
        diff = self.difference(torch.cat([f_manual, f_assembly], 1))
        b, d, h, w = diff.shape
        memory = diff.flatten(2).transpose(1, 2) + sine_positions(h, w, d, diff.device)
        for layer in self.encoder:
            memory = layer(memory)
        x = self._queries(batch)
        pad = ~batch["part_mask"]
        outputs = []
        for layer in self.decoder:
            x = layer(x, memory, tgt_key_padding_mask=pad)
            outputs.append(self._heads(self.decoder_norm(x)))
        return outputs

    def _heads(self, x: torch.Tensor) -> dict:
        pos = self.position_head(x).reshape(*x.shape[:2], 3, GRID)
        return {
            "status": self.status_head(x),
            "rotation": self.rotation_head(x),
            "x": pos[:, :, 0],
            "y": pos[:, :, 1],
            "z": pos[:, :, 2],
        }

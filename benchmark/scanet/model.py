"""The SCANet network (docs/models/scanet.md): backbone, difference extractor, component queries,
DETR-style transformer with padding masked, and the status / rotation / position heads.

`Scanet(config, table)(batch)` returns one dict of logits per decoder layer (the last is the
answer; the others feed the auxiliary losses): `status` (B, P, 4), `rotation` (B, P, 4),
`x`, `y`, `z` (B, P, 130) (the position head predicts offsets from the assembler's bins, gathered
into absolute bins), and `seats` (B, P, C) (one score per seat, `SEAT_PAD` on padded seats).
Padded parts are never encoded, never attended to, and their rows are meaningless.

The config's switches (docs/models/scanet.md "Ablations", "Deviations") remove the Assemble-Shape
branch, the query's image encoder or its pose MLP, and choose the query voxels, the part code
and where the positional terms go; their defaults build the model of `small` checkpoints.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from legoeca.nets import (
    DetrDecoderLayer,
    DetrEncoderLayer,
    Residual,
    ShapeConditionedHourglass,
    ShapeEncoder,
    SmallResNet,
    VoxelCodeEncoder,
    project_to_image,
)

from .config import GRID, ScanetConfig
from .data import TOP_POINTS, PartTable

N_STATUS = 4
N_YAWS = 4
SEAT_PAD = -1e4  # the score of a padded seat: no softmax weight, finite in bfloat16


def sine_encoding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """DETR's 1-D sine encoding of positions `t` (N,) in [0, 1] across the image, (N, dim)."""
    n = dim // 2
    freq = 1.0 / (10000 ** (torch.arange(n, device=t.device, dtype=torch.float32) / n))
    angle = t.float()[:, None] * (2 * math.pi) * freq[None]
    return torch.cat([angle.sin(), angle.cos()], 1)


def sine_positions(h: int, w: int, dim: int, device) -> torch.Tensor:
    """DETR's 2-D sine positional encoding of the pixel centres of an h x w map, (h * w, dim):
    the y encoding then the x encoding, `dim / 2` each."""
    ys = (torch.arange(h, device=device, dtype=torch.float32) + 0.5) / h
    xs = (torch.arange(w, device=device, dtype=torch.float32) + 0.5) / w
    pe_y = sine_encoding(ys, dim // 2)[:, None, :].expand(h, w, -1)
    pe_x = sine_encoding(xs, dim // 2)[None, :, :].expand(h, w, -1)
    return torch.cat([pe_y, pe_x], -1).reshape(h * w, -1)


def sine_points(uv: torch.Tensor, dim: int) -> torch.Tensor:
    """The same encoding at points (N, 2) given as (u, v) in [-1, 1] (`grid_sample`
    coordinates), (N, dim): a point at a pixel centre gets that pixel's `sine_positions` row."""
    t = (uv.float() + 1.0) / 2.0
    return torch.cat([sine_encoding(t[:, 1], dim // 2), sine_encoding(t[:, 0], dim // 2)], -1)


def sample_at(features: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """Features (B, C, H, W) sampled bilinearly at points uv (B, P, 2) in [-1, 1] -> (B, P, C)
    (zero outside the image)."""
    grid = uv.to(features.dtype)[:, :, None, :]
    out = F.grid_sample(features, grid, mode="bilinear", align_corners=False)
    return out[..., 0].transpose(1, 2)


def relative_to_absolute(rel: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """Position logits relative to the assembler's bin (..., 2 * GRID - 1), offsets -(GRID - 1)
    .. GRID - 1, as absolute bin logits (..., GRID): bin b gets rel[b - bins + GRID - 1]."""
    index = torch.arange(GRID, device=rel.device) - bins[..., None] + (GRID - 1)
    return rel.gather(-1, index)


def part_colour(crops: torch.Tensor) -> torch.Tensor:
    """The mean colour (N, 3) of each crop's part pixels (N, 3, h, w) in [0, 1]: the pixels
    that are not the white background (black when a crop shows no part)."""
    part = (crops < 0.98).any(1, keepdim=True).to(crops.dtype)
    return (crops * part).sum((2, 3)) / part.sum((2, 3)).clamp(min=1.0)


def _mlp(din: int, dhid: int, dout: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(din, dhid), nn.ReLU(inplace=True), nn.Linear(dhid, dout))


def _encoder_layer(d: int, heads: int, ffn: int, dropout: float) -> nn.Module:
    return nn.TransformerEncoderLayer(d, heads, ffn, dropout, batch_first=True)


def _decoder_layer(d: int, heads: int, ffn: int, dropout: float) -> nn.Module:
    return nn.TransformerDecoderLayer(d, heads, ffn, dropout, batch_first=True)


def part_cells(table: PartTable) -> tuple[torch.Tensor, torch.Tensor]:
    """Every part type's voxels at each yaw, in the part's own frame (row 4 * type + yaw):
    (T * 4, V, 3) int64 padded to the largest count V, and the counts (T * 4,)."""
    voxels = [table.catalog[pid].voxels_at(yaw) for pid in table.ids for yaw in range(4)]
    count = torch.tensor([len(v) for v in voxels])
    cells = torch.zeros(len(voxels), int(count.max()), 3, dtype=torch.int64)
    for i, v in enumerate(voxels):
        cells[i, : len(v)] = torch.from_numpy(np.asarray(v, np.int64))
    return cells, count


def posed_grids(
    cells: torch.Tensor, count: torch.Tensor, bins: torch.Tensor, pool: int, side: int
) -> torch.Tensor:
    """Parts placed in the pooled shape grid: each part's own voxels `cells` (N, V, 3) (the
    first `count` (N,) of them real) moved to its position `bins` (N, 3) (a pose's bins are
    the grid index of its origin) and max-pooled by `pool`, as (N, side, side, side) float."""
    n, v = cells.shape[:2]
    at = torch.div(cells + bins[:, None], pool, rounding_mode="floor")
    real = torch.arange(v, device=cells.device)[None] < count[:, None]
    real &= ((at >= 0) & (at < side)).all(-1)
    flat = (at[..., 0] * side + at[..., 1]) * side + at[..., 2]
    flat = torch.where(real, flat, side**3)  # one spare slot collects padding and outside cells
    grid = torch.zeros(n, side**3 + 1, device=cells.device)
    grid.scatter_(1, flat, 1.0)
    return grid[:, :-1].reshape(n, side, side, side)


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
        code_dim = c.part_code_dim * (c.part_types if c.part_code == "concat" else 1)
        self.backbone = ShapeConditionedHourglass(
            3 + c.shape_channels, c.hourglass, code_dim, c.feature_dim, c.stacks, c.stem
        )
        fused = (2 if c.assembly_branch else 1) * c.feature_dim  # the difference input
        self.difference = nn.Sequential(
            Residual(fused, c.d_model, stride=2), Residual(c.d_model, c.d_model, 2)
        )
        # component pose encoder: [3-D voxels + 6-D pose | 2-D image], d_model / 2 each; without
        # the image encoder the first half widens to the whole query (docs/models/scanet.md)
        half = c.d_model // 2
        width = half if c.image_encoder else c.d_model
        self.part_voxels = VoxelCodeEncoder(c.part_encoder, width)
        if c.pose_encoder:
            self.pose = _mlp(6, width, width)
        if c.image_encoder:
            self.crop = SmallResNet(c.resnet_widths, c.resnet_blocks, half)
        if c.query_voxels == "posed":
            cells, count = part_cells(table)
            self.register_buffer("part_cells", cells, persistent=False)
            self.register_buffer("part_cell_count", count, persistent=False)
        # reference points (our addition, docs/models/scanet.md): the difference-extractor input at
        # the part's image position, and a sine encoding of that position
        self.reference_features = nn.Linear(fused, c.d_model)
        self.reference_position = nn.Linear(c.d_model, c.d_model)
        # transformer
        every = c.positions == "every-layer"
        encoder_layer = DetrEncoderLayer if every else _encoder_layer
        decoder_layer = DetrDecoderLayer if every else _decoder_layer
        self.encoder = nn.ModuleList(
            encoder_layer(c.d_model, c.heads, c.ffn, c.dropout) for _ in range(c.encoder_layers)
        )
        self.decoder = nn.ModuleList(
            decoder_layer(c.d_model, c.heads, c.ffn, c.dropout) for _ in range(c.decoder_layers)
        )
        self.decoder_norm = nn.LayerNorm(c.d_model)
        # component pose corrector
        # with `status_evidence` (a mend, docs/models/scanet.md "Deviations") the status head also
        # reads the seat evidence of the assembler's own pose: its seat feature (the manual's
        # and the render's colours there) and the seat head's log-probability of keeping it
        if c.status_evidence:
            self.evidence = nn.Linear(c.d_model + 1, c.d_model)
        status_in = (2 if c.status_evidence else 1) * c.d_model
        self.status_head = _mlp(status_in, c.d_model, N_STATUS)
        self.rotation_head = _mlp(c.d_model, c.d_model, N_YAWS)
        # relative to the assembler's bin (our addition, docs/models/scanet.md)
        self.position_head = _mlp(c.d_model, c.d_model, 3 * (2 * GRID - 1))
        # seat head (our addition, docs/models/scanet.md): each seat's image evidence, its yaw and
        # whether it is the assembler's position, scored against the part's query
        self.seat_features = nn.Linear(fused, c.d_model)
        looks = (2 if c.assembly_branch else 1) * (2 if c.image_encoder else 1)
        self.seat_colours = _mlp(looks * 3 * len(TOP_POINTS), c.d_model, c.d_model)
        self.seat_yaw = nn.Embedding(N_YAWS, c.d_model)
        self.seat_same = nn.Embedding(2, c.d_model)
        self.seat_query = nn.Linear(c.d_model, c.d_model)
        self.seat_score = nn.Sequential(nn.ReLU(inplace=True), nn.Linear(c.d_model, 1))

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
        """The step's part types as one code per example: the masked mean of the parts' voxel
        codes (`mean`), or the codes of its unique types in `part_types` slots, zero-padded and
        concatenated (`concat`, the reference's; types past the slots are dropped)."""
        mask = batch["part_mask"]
        if self.config.part_code == "concat":
            k = self.config.part_types
            unique = [torch.unique(t[m])[:k] for t, m in zip(batch["part_type"], mask, strict=True)]
            codes = self.part_codes(self.part_grids[4 * torch.cat(unique)])
            slots = codes.new_zeros(len(unique), k, codes.shape[-1])
            for i, part in enumerate(torch.split(codes, [len(u) for u in unique])):
                slots[i, : len(part)] = part
            return slots.flatten(1)
        grids = self.part_grids[4 * batch["part_type"][mask]]
        codes = self.part_codes(grids)
        full = codes.new_zeros(*mask.shape, codes.shape[-1])
        full[mask] = codes
        return full.sum(1) / mask.sum(1, keepdim=True).clamp(min=1)

    def _query_grids(self, batch: dict) -> torch.Tensor:
        """The real parts' voxel grids for the queries: at the assembler's yaw (`yaw`), unposed
        (`canonical`), or placed at the assembler's pose in the pooled shape grid (`posed`)."""
        c, mask = self.config, batch["part_mask"]
        rows = 4 * batch["part_type"][mask]
        if c.query_voxels == "canonical":
            return self.part_grids[rows]
        rows = rows + batch["part_yaw"][mask]
        if c.query_voxels == "yaw":
            return self.part_grids[rows]
        bins = batch["predicted_bins"][mask]
        return posed_grids(
            self.part_cells[rows], self.part_cell_count[rows], bins, c.voxel_pool, c.voxel_side
        )

    def _queries(self, batch: dict, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Component features (B, P, d_model), with each part's reference point (`features`:
        the difference extractor's input), and each part's colour (B, P, 3), read off its crop
        (None without the image encoder); padded rows stay zero and are never encoded."""
        c, mask = self.config, batch["part_mask"]
        feats = self.part_voxels(self._query_grids(batch))
        if c.pose_encoder:
            feats = feats + self.pose(batch["pose6"][mask])
        colour = None
        if c.image_encoder:
            crops = batch["crops"][mask].float() / 255.0
            feats = torch.cat([feats, self.crop(crops)], -1)
            found = part_colour(crops)  # float32 whatever the autocast: its own dtype
            colour = found.new_zeros(*mask.shape, 3)
            colour[mask] = found
        uv = batch["part_uv"]
        feats = feats + self.reference_features(sample_at(features, uv)[mask])
        feats = feats + self.reference_position(sine_points(uv[mask], c.d_model))
        full = feats.new_zeros(*mask.shape, feats.shape[-1])
        full[mask] = feats
        return full, colour

    def _seats(self, batch: dict, features: torch.Tensor, colour) -> torch.Tensor:
        """Seat features (B, P, C, d_model): `features` (the difference extractor's input)
        sampled where the seated part's centre falls, its sine encoding, yaw and sameness,
        and the colours of the images on its top face (the manual's, and the render's with the
        assembly branch), next to the part's `colour` (B, P, 3) when there is one."""
        b, p, c = batch["seat_mask"].shape
        uv = batch["seat_uv"]
        sampled = sample_at(features, uv.reshape(b, p * c, 2)).reshape(b, p, c, -1)
        where = sine_points(uv.reshape(-1, 2), self.config.d_model).reshape(b, p, c, -1)
        seen = batch["seat_colours"].float() / 255.0  # (B, P, C, K, 6): manual, render
        looks = [seen[..., :3], seen[..., 3:]] if self.config.assembly_branch else [seen[..., :3]]
        if colour is not None:
            tint = colour[:, :, None, None]
            looks += [look - tint for look in looks]
        return (
            self.seat_features(sampled)
            + self.seat_colours(torch.cat(looks, -1).flatten(3))
            + self.reference_position(where)
            + self.seat_yaw(batch["seats"][..., 3])
            + self.seat_same(batch["seat_same"])
        )

    # -- forward --------------------------------------------------------------------------------
    def forward(self, batch: dict) -> list[dict]:
        code = self._step_code(batch)
        fused = self._branch(
            batch["manual_image"].float() / 255.0, batch["shape_before"], batch, code
        )
        if self.config.assembly_branch:
            f_assembly = self._branch(
                batch["render"].float() / 255.0, batch["shape_after"], batch, code
            )
            fused = torch.cat([fused, f_assembly], 1)
        diff = self.difference(fused)
        b, d, h, w = diff.shape
        tokens, pos = diff.flatten(2).transpose(1, 2), sine_positions(h, w, d, diff.device)
        if self.config.positions == "every-layer":
            return self._detr(batch, fused, tokens, pos)
        memory = tokens + pos
        for layer in self.encoder:
            memory = layer(memory)
        x, colour = self._queries(batch, fused)
        seats = self._seats(batch, fused, colour)
        pad = ~batch["part_mask"]
        outputs = []
        for layer in self.decoder:
            x = layer(x, memory, tgt_key_padding_mask=pad)
            outputs.append(self._heads(self.decoder_norm(x), batch, seats))
        return outputs

    def _detr(self, batch: dict, fused, tokens, pos) -> list[dict]:
        """The transformer as DETR's: the positional terms at every layer, the component
        features as the query embedding, and the decoder input starting at zero."""
        memory = tokens
        for layer in self.encoder:
            memory = layer(memory, pos)
        query, colour = self._queries(batch, fused)
        seats = self._seats(batch, fused, colour)
        pad = ~batch["part_mask"]
        x, outputs = torch.zeros_like(query), []
        for layer in self.decoder:
            x = layer(x, memory, query, pos, pad)
            outputs.append(self._heads(self.decoder_norm(x), batch, seats))
        return outputs

    def _heads(self, x: torch.Tensor, batch: dict, seats: torch.Tensor) -> dict:
        rel = self.position_head(x).reshape(*x.shape[:2], 3, 2 * GRID - 1)
        pos = relative_to_absolute(rel, batch["predicted_bins"])
        seat = self.seat_score(self.seat_query(x)[:, :, None] + seats)[..., 0]
        seat = seat.masked_fill(~batch["seat_mask"], SEAT_PAD)
        status_in = x
        if self.config.status_evidence:
            keep = seat.float().log_softmax(-1)[..., :1].to(seats.dtype)
            status_in = torch.cat([x, self.evidence(torch.cat([seats[:, :, 0], keep], -1))], -1)
        return {
            "status": self.status_head(status_in),
            "rotation": self.rotation_head(x),
            "x": pos[:, :, 0],
            "y": pos[:, :, 1],
            "z": pos[:, :, 2],
            "seats": seat,
        }

"""DETR's transformer layers (post-norm), with the positional terms added at every layer
(docs/models/scanet.md "Deviations"): the memory's encoding to the queries and keys of every encoder
self-attention and to the keys of every decoder cross-attention, the query embedding to the
queries and keys of every decoder self-attention and to the queries of its cross-attention.
The values never carry a positional term."""

from __future__ import annotations

import torch
from torch import nn


class _FeedForward(nn.Sequential):
    def __init__(self, d: int, ffn: int, dropout: float) -> None:
        super().__init__(
            nn.Linear(d, ffn), nn.ReLU(inplace=True), nn.Dropout(dropout), nn.Linear(ffn, d)
        )


class DetrEncoderLayer(nn.Module):
    """Self-attention over the memory tokens (B, N, d), `pos` (N, d) or (B, N, d) added to
    its queries and keys, then a feed-forward block; each with dropout, residual, LayerNorm."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.ffn = _FeedForward(d, ffn, dropout)
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop1, self.drop2 = nn.Dropout(dropout), nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        q = x + pos
        x = self.norm1(x + self.drop1(self.self_attn(q, q, x, need_weights=False)[0]))
        return self.norm2(x + self.drop2(self.ffn(x)))


class DetrDecoderLayer(nn.Module):
    """Self-attention over the queries, with `query_pos` (B, P, d) added to its queries and
    keys and padded queries masked (`pad` (B, P) True on padding); cross-attention from
    `tgt + query_pos` to `memory + pos`; then a feed-forward block."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.ffn = _FeedForward(d, ffn, dropout)
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop1, self.drop2, self.drop3 = (nn.Dropout(dropout) for _ in range(3))

    def forward(
        self,
        tgt: torch.Tensor,
        memory: torch.Tensor,
        query_pos: torch.Tensor,
        pos: torch.Tensor,
        pad: torch.Tensor,
    ) -> torch.Tensor:
        q = tgt + query_pos
        att = self.self_attn(q, q, tgt, key_padding_mask=pad, need_weights=False)[0]
        tgt = self.norm1(tgt + self.drop1(att))
        att = self.cross_attn(tgt + query_pos, memory + pos, memory, need_weights=False)[0]
        tgt = self.norm2(tgt + self.drop2(att))
        return self.norm3(tgt + self.drop3(self.ffn(tgt)))

"""SCANet's loss (docs/SCANET.md): alpha * CE(x + y + z) + beta * CE(yaw) + gamma * CE(status),
over real parts only, on every decoder layer's heads, averaged over the layers."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .config import ScanetConfig


def layer_loss(out: dict, batch: dict, config: ScanetConfig) -> dict[str, torch.Tensor]:
    """The three terms of one decoder layer (means over the real parts of the batch)."""
    m = batch["part_mask"]
    pos = batch["position"][m]
    position = sum(F.cross_entropy(out[axis][m].float(), pos[:, i]) for i, axis in enumerate("xyz"))
    rotation = F.cross_entropy(out["rotation"][m].float(), batch["rotation"][m])
    status = F.cross_entropy(out["status"][m].float(), batch["status"][m])
    total = config.alpha * position + config.beta * rotation + config.gamma * status
    return {"loss": total, "position": position, "rotation": rotation, "status": status}


def scanet_loss(outputs: list[dict], batch: dict, config: ScanetConfig) -> dict[str, torch.Tensor]:
    """Every term averaged over the decoder layers (the auxiliary losses)."""
    per_layer = [layer_loss(o, batch, config) for o in outputs]
    return {k: torch.stack([p[k] for p in per_layer]).mean() for k in per_layer[0]}

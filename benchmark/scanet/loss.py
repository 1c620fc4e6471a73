"""SCANet's loss (docs/models/scanet.md): alpha * CE(x + y + z) + beta * CE(yaw) + gamma *
CE(status) + delta * CE(seat), on every decoder layer's heads, averaged over the layers. The status
term covers every real part; the position term the parts whose position is wrong (status position
or both) and the rotation term those whose yaw is wrong (rotation or both): the policy reads a
pose head only when the status says that part of the pose is wrong, so that is the question
each head learns. The seat term covers every part whose true position is one of its seats:
row 0, the assembler's own, for the parts whose position is right."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from legoeca.assembly import STATUSES

from .config import ScanetConfig

POSITION_WRONG = tuple(STATUSES.index(s) for s in ("position", "both"))
ROTATION_WRONG = tuple(STATUSES.index(s) for s in ("rotation", "both"))


def _ce(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy over the rows given; 0 (still in the graph) when there are none."""
    if len(target) == 0:
        return logits.float().sum() * 0.0
    return F.cross_entropy(logits.float(), target)


def layer_loss(out: dict, batch: dict, config: ScanetConfig) -> dict[str, torch.Tensor]:
    """The four terms of one decoder layer, position, rotation, status and seat (means over
    the parts each one covers)."""
    m = batch["part_mask"]
    status = batch["status"]
    pos_m = m & torch.isin(status, torch.tensor(POSITION_WRONG, device=status.device))
    rot_m = m & torch.isin(status, torch.tensor(ROTATION_WRONG, device=status.device))
    pos = batch["position"][pos_m]
    position = sum(_ce(out[axis][pos_m], pos[:, i]) for i, axis in enumerate("xyz"))
    rotation = _ce(out["rotation"][rot_m], batch["rotation"][rot_m])
    status_loss = _ce(out["status"][m], status[m])
    seat_m = m & (batch["seat_target"] >= 0)
    seat = _ce(out["seats"][seat_m], batch["seat_target"][seat_m])
    total = (
        config.alpha * position
        + config.beta * rotation
        + config.gamma * status_loss
        + config.delta * seat
    )
    return {
        "loss": total,
        "position": position,
        "rotation": rotation,
        "status": status_loss,
        "seat": seat,
    }


def scanet_loss(outputs: list[dict], batch: dict, config: ScanetConfig) -> dict[str, torch.Tensor]:
    """Every term averaged over the decoder layers (the auxiliary losses)."""
    per_layer = [layer_loss(o, batch, config) for o in outputs]
    return {k: torch.stack([p[k] for p in per_layer]).mean() for k in per_layer[0]}

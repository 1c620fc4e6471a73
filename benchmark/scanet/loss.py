"""SCANet's loss (docs/models/scanet.md): alpha * CE(x + y + z) + beta * CE(yaw) + gamma *
CE(status) + delta * CE(seat), on every decoder layer's heads, averaged over the layers. The status
term covers every real part; the position term the parts whose position is wrong (status position
or both) and the rotation term those whose yaw is wrong (rotation or both): the policy reads a
pose head only when the status says that part of the pose is wrong, so that is the question
each head learns. The seat term covers every part whose true pose is one of its seats: row 0,
the assembler's own, for the correct parts; for a rotation-only error the true yaw at the same
position (`rotation_seat: true`) or row 0 (`assembler`, the shipped weights' recipe). The status
term may weigh its classes (`status_weights`; docs/models/scanet.md "Deviations")."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from legoeca.assembly import STATUSES

from .config import ScanetConfig

POSITION_WRONG = tuple(STATUSES.index(s) for s in ("position", "both"))
ROTATION_WRONG = tuple(STATUSES.index(s) for s in ("rotation", "both"))


def _ce(
    logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None = None
) -> torch.Tensor:
    """Mean cross-entropy over the rows given (weighted by class with `weight`); 0 (still in
    the graph) when there are none."""
    if len(target) == 0:
        return logits.float().sum() * 0.0
    return F.cross_entropy(logits.float(), target, weight=weight)


def status_weights(config: ScanetConfig, counts) -> list[float] | None:
    """The status classes' loss weights for the train split's per-class part `counts` (4,):
    None (unweighted, `none`); `balanced`, each class as if it held a quarter of the parts;
    `share`, the correct class as if it held `status_correct_share` of them and the wrong ones
    the rest, in their train proportions (the benchmark's prior is about 40 % correct). Each
    weight is 1 where a class is absent, and the weights are scaled to a mean of 1 per part."""
    if config.status_weighting == "none":
        return None
    n = [float(c) for c in counts]
    total, wrong = sum(n), sum(n[1:])
    if config.status_weighting == "balanced":
        w = [total / (len(n) * c) if c else 1.0 for c in n]
    else:
        share = config.status_correct_share
        w = [share * total / n[0] if n[0] else 1.0]
        w += [(1.0 - share) * total / wrong if wrong else 1.0] * (len(n) - 1)
    mean = sum(wi * ci for wi, ci in zip(w, n, strict=True)) / max(total, 1.0)
    return [wi / mean for wi in w] if mean > 0 else w


def seat_targets(batch: dict, config: ScanetConfig) -> torch.Tensor:
    """The seat head's target row per part: the prepared one (the true pose's row, -1 when the
    true pose is no seat), but row 0 for rotation-only errors under `rotation_seat: assembler`."""
    target = batch["seat_target"]
    if config.rotation_seat == "assembler":
        target = torch.where(batch["status"] == STATUSES.index("rotation"), 0, target)
    return target


def layer_loss(
    out: dict, batch: dict, config: ScanetConfig, weight: torch.Tensor | None = None
) -> dict[str, torch.Tensor]:
    """The four terms of one decoder layer, position, rotation, status (its classes weighted
    by `weight`) and seat (means over the parts each one covers)."""
    m = batch["part_mask"]
    status = batch["status"]
    pos_m = m & torch.isin(status, torch.tensor(POSITION_WRONG, device=status.device))
    rot_m = m & torch.isin(status, torch.tensor(ROTATION_WRONG, device=status.device))
    pos = batch["position"][pos_m]
    position = sum(_ce(out[axis][pos_m], pos[:, i]) for i, axis in enumerate("xyz"))
    rotation = _ce(out["rotation"][rot_m], batch["rotation"][rot_m])
    status_loss = _ce(out["status"][m], status[m], weight)
    target = seat_targets(batch, config)
    seat_m = m & (target >= 0)
    seat = _ce(out["seats"][seat_m], target[seat_m])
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


def scanet_loss(
    outputs: list[dict], batch: dict, config: ScanetConfig, status_weight: list[float] | None = None
) -> dict[str, torch.Tensor]:
    """Every term averaged over the decoder layers (the auxiliary losses); `status_weight`
    the status classes' weights (`status_weights`), None for unweighted."""
    device = batch["status"].device
    weight = None if status_weight is None else torch.tensor(status_weight, device=device)
    per_layer = [layer_loss(o, batch, config, weight) for o in outputs]
    return {k: torch.stack([p[k] for p in per_layer]).mean() for k in per_layer[0]}

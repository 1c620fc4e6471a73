"""SCANet's learning-rate schedule (docs/models/scanet.md, "Training"): linear warm-up over the
first `warmup` optimiser steps, then constant, a step decay (x `lr_decay` after `lr_drop`
epochs, DETR's) or a cosine decay to 0 at the run's last step. A pure function of the step, so
a resumed run follows the same rates as one that was never stopped."""

from __future__ import annotations

import math

from .config import ScanetConfig


def optimiser_steps(batches: int, accumulate: int) -> int:
    """Optimiser steps in an epoch of `batches` batches (the last partial accumulation steps)."""
    return -(-batches // accumulate)


def lr_factor(config: ScanetConfig, step: int, steps_per_epoch: int, epochs: int) -> float:
    """The rate at optimiser step `step` (0-based, counted over the whole run) as a multiple
    of `config.lr`, in a run of `epochs` epochs of `steps_per_epoch` optimiser steps."""
    if step < config.warmup:
        return (step + 1) / config.warmup
    if config.schedule == "step":
        return config.lr_decay if step // max(steps_per_epoch, 1) >= config.lr_drop else 1.0
    if config.schedule == "cosine":
        span = max(epochs * steps_per_epoch - config.warmup - 1, 1)
        t = min((step - config.warmup) / span, 1.0)
        return 0.5 * (1.0 + math.cos(math.pi * t))
    return 1.0

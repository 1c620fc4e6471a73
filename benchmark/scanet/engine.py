"""One training epoch and one evaluation of SCANet, over prepared examples read by a torch
DataLoader (docs/models/scanet.md, "Training"): batches in a seeded order that does not depend on
the number of loader workers, pinned memory and non-blocking copies on CUDA, and no host-device
sync inside the loop (the loss is summed on the device and read once per epoch). The val
policy accuracies use the benchmark corrector's own decision code (`policy.correct_part`)."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import DataLoader

from legoeca.assembly import STATUSES, Pose, pose_status
from legoeca.parts import default_catalog

from .checkpoint import autocast
from .config import ScanetConfig
from .data import collate
from .lattice import fold_yaw
from .loss import scanet_loss
from .model import Scanet
from .policy import POLICIES, best_position, best_seat, correct_part, part_heads

#: the val accuracy column of each policy
POLICY_COLUMNS = {name: f"val_{name.replace('-', '_')}_acc" for name in POLICIES}
#: the thresholds `tune` and the per-epoch selection sweep, both sides of 0.5 (None: argmax)
THRESHOLDS = (None, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
EVAL_COLUMNS = (
    "val_loss",
    "val_status_acc",
    "val_status_auc",
    "val_majority_acc",
    "val_position_acc_wrong",
    "val_rotation_acc_wrong",
    "val_seat_acc_wrong",
    *POLICY_COLUMNS.values(),
    "val_best_acc",
    "val_assembler_acc",
)


@dataclass(frozen=True)
class Loop:
    """How batches reach the model: device, precision, loader worker processes."""

    device: torch.device
    precision: str = "fp32"
    workers: int = 0


@dataclass(frozen=True)
class EpochStats:
    """One epoch: mean loss, examples, seconds in all and seconds spent waiting for data."""

    loss: float
    examples: int
    seconds: float
    data_wait: float
    steps: int


def batches_of(n: int, batch_size: int, seed: int | None) -> list[list[int]]:
    """Example indices in batches: a seeded shuffle (torch.randperm), or in order for None."""
    if seed is None:
        order = list(range(n))
    else:
        order = torch.randperm(n, generator=torch.Generator().manual_seed(seed)).tolist()
    return [order[i : i + batch_size] for i in range(0, n, batch_size)]


def loader(dataset, batches: list[list[int]], loop: Loop) -> DataLoader:
    """A DataLoader over fixed batches. Its own generator (not torch's global one) seeds the
    workers, so a run draws the same random numbers whatever `loop.workers` is."""
    return DataLoader(
        dataset,
        batch_sampler=batches,
        collate_fn=collate,
        num_workers=loop.workers,
        pin_memory=loop.device.type == "cuda",
        generator=torch.Generator().manual_seed(0),
        prefetch_factor=4 if loop.workers else None,
    )


def _move(batch: dict, device: torch.device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def train_one_epoch(
    model: Scanet,
    optimiser: torch.optim.Optimizer,
    dataset,
    config: ScanetConfig,
    loop: Loop,
    order_seed: int,
    label: str = "epoch",
    progress: bool = True,
    max_steps: int | None = None,
    lr_at: Callable[[int], float] | None = None,
    status_weight: list[float] | None = None,
) -> EpochStats:
    """One pass over `dataset` in the seeded order, AdamW with gradient accumulation; the
    rate of the epoch's k-th optimiser step is `lr_at(k)` (the optimiser's own without),
    gradients clipped to norm `config.clip` (when > 0); the status classes weighted by
    `status_weight` (`loss.status_weights`)."""
    from tqdm import tqdm

    model.train()
    batches = batches_of(len(dataset), config.batch_size, order_seed)[:max_steps]
    total = torch.zeros((), device=loop.device)
    seen, waited = 0, 0.0
    bar = tqdm(
        total=len(batches),
        desc=label,
        unit="batch",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    optimiser.zero_grad(set_to_none=True)
    t0 = time.perf_counter()
    ready = time.perf_counter()
    steps = 0
    for i, cpu_batch in enumerate(loader(dataset, batches, loop)):
        waited += time.perf_counter() - ready
        batch = _move(cpu_batch, loop.device)
        n = len(batches[i])
        with autocast(loop.device, loop.precision):
            loss = scanet_loss(model(batch), batch, config, status_weight)["loss"]
        (loss / config.accumulate).backward()
        if (i + 1) % config.accumulate == 0 or i + 1 == len(batches):
            if lr_at is not None:
                for group in optimiser.param_groups:
                    group["lr"] = lr_at(steps)
            if config.clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), config.clip)
            optimiser.step()
            steps += 1
            optimiser.zero_grad(set_to_none=True)
        total += loss.detach().float() * n
        seen += n
        bar.update(1)
        if progress and (i % 50 == 0 or i + 1 == len(batches)):
            bar.set_postfix(loss=f"{float(total) / seen:.3f}")  # a sync, now and then only
        ready = time.perf_counter()
    bar.close()
    if loop.device.type == "cuda":
        torch.cuda.synchronize(loop.device)
    seconds = time.perf_counter() - t0
    return EpochStats(float(total) / max(seen, 1), seen, seconds, waited, len(batches))


@dataclass(frozen=True)
class ValPart:
    """One real val part: the part, the assembler's and the correct pose, the true status
    index, its position bins target, and its head outputs as probabilities."""

    part: object
    current: Pose
    correct: Pose
    truth: int
    position: tuple[int, int, int]
    heads: object


@torch.no_grad()
def val_parts(
    model: Scanet, dataset, config: ScanetConfig, loop: Loop, status_weight=None
) -> tuple[list[ValPart], float]:
    """The last decoder layer's outputs on every real part of `dataset`, in order, and the
    mean val loss (status classes weighted by `status_weight`): (list of ValPart, loss)."""
    model.eval()
    catalog = default_catalog()
    losses, n_batches, out = 0.0, 0, []
    keys = ("status", "position", "predicted", "correct", "part_type", "seats", "seat_mask")
    for cpu_batch in loader(dataset, batches_of(len(dataset), config.batch_size, None), loop):
        batch = _move(cpu_batch, loop.device)
        with autocast(loop.device, loop.precision):
            outputs = model(batch)
        losses += float(scanet_loss(outputs, batch, config, status_weight)["loss"])
        n_batches += 1
        last = {k: v.float().softmax(-1).cpu().numpy() for k, v in outputs[-1].items()}
        cpu = {k: cpu_batch[k].numpy() for k in keys}
        for b, p in zip(*np.nonzero(cpu_batch["part_mask"].numpy()), strict=True):
            out.append(
                ValPart(
                    catalog[catalog.ids[int(cpu["part_type"][b, p])]],
                    Pose.from_list(cpu["predicted"][b, p].tolist()),
                    Pose.from_list(cpu["correct"][b, p].tolist()),
                    int(cpu["status"][b, p]),
                    tuple(int(v) for v in cpu["position"][b, p]),
                    part_heads(last, cpu["seats"], cpu["seat_mask"], b, p),
                )
            )
    return out, losses / max(n_batches, 1)


def policy_accuracy(parts: list[ValPart], policy: str, threshold: float | None = None) -> float:
    """The share of parts that `policy` (at `threshold`) leaves at their correct pose."""
    right = sum(
        pose_status(
            v.part, correct_part(v.part, v.current, v.heads, threshold, policy)[1], v.correct
        )
        == "correct"
        for v in parts
    )
    return right / max(len(parts), 1)


def sweep(
    parts: list[ValPart], thresholds: tuple[float | None, ...] = THRESHOLDS
) -> tuple[list[dict], dict]:
    """Val accuracy of every (policy, threshold), and the best pair (ties to the earlier
    listed: no threshold first): what `tune` chooses and `select: policy` selects by."""
    rows = [
        {"policy": p, "threshold": t, "val_acc": policy_accuracy(parts, p, t)}
        for p in POLICIES
        for t in thresholds
    ]
    return rows, max(rows, key=lambda r: r["val_acc"])  # max keeps the first of equal ones


def auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """The area under the ROC curve of `scores` for the `positive` rows (Mann-Whitney, ties
    counted half); NaN without both kinds of rows."""
    scores, positive = np.asarray(scores, float), np.asarray(positive, bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    _, inverse, counts = np.unique(scores, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts)
    ranks = (ends - (counts - 1) / 2.0)[inverse]  # average 1-based ranks of tied scores
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def evaluate(model: Scanet, dataset, config: ScanetConfig, loop: Loop, status_weight=None) -> dict:
    """Val loss and accuracies of the last decoder layer: status next to the majority-class
    share, and the AUC of the status head's P(not correct) for the wrong parts; SimCC
    position, best seat and rotation on the parts wrong there; the share of parts each policy
    leaves correct, the best of the `sweep`, next to the assembler's share (`EVAL_COLUMNS`)."""
    parts, loss = val_parts(model, dataset, config, loop, status_weight)
    n = max(len(parts), 1)
    counts = dict.fromkeys(range(len(STATUSES)), 0)
    hit = dict.fromkeys(("status", "pos", "pos_n", "seat", "rot", "rot_n"), 0)
    for v in parts:
        status = STATUSES[v.truth]
        counts[v.truth] += 1
        hit["status"] += int(np.argmax(v.heads.status)) == v.truth
        if status in ("position", "both"):
            hit["pos_n"] += 1
            hit["pos"] += best_position(v.heads) == v.position
            seat = best_seat(v.part, v.current, v.heads, status)
            hit["seat"] += seat is not None and pose_status(v.part, seat, v.correct) in (
                "correct",
                "rotation",
            )
        if status in ("rotation", "both"):
            hit["rot_n"] += 1
            hit["rot"] += int(np.argmax(v.heads.rotation)) == fold_yaw(v.part, v.correct.yaw)
    wrong = np.array([v.truth != 0 for v in parts], bool)
    row = {
        "val_loss": loss,
        "val_status_acc": hit["status"] / n,
        "val_status_auc": auc([1.0 - float(v.heads.status[0]) for v in parts], wrong),
        "val_majority_acc": max(counts.values()) / n,
        "val_position_acc_wrong": hit["pos"] / hit["pos_n"] if hit["pos_n"] else math.nan,
        "val_rotation_acc_wrong": hit["rot"] / hit["rot_n"] if hit["rot_n"] else math.nan,
        "val_seat_acc_wrong": hit["seat"] / hit["pos_n"] if hit["pos_n"] else math.nan,
        **{column: policy_accuracy(parts, name) for name, column in POLICY_COLUMNS.items()},
        "val_best_acc": sweep(parts)[1]["val_acc"],
        "val_assembler_acc": counts[0] / n,
    }
    return {k: float(v) for k, v in row.items()}

"""Train SCANet on a generated dataset (docs/models/scanet.md): `legoeca-bench train scanet ...`.

The dataset's train and val examples are prepared once into a cache (`cache.py`; made here on
first use). Each epoch is a seeded shuffle of the train split (`engine.train_one_epoch`), then
the val split (`engine.evaluate`). `RUN/log.csv`, `RUN/curves.png` and `RUN/last.pt` are
rewritten after every epoch (the checkpoint atomically), `RUN/best.pt` when the epoch is the
best so far by the config's `select` (`selection_score`). `--resume` continues from
`RUN/last.pt`, bit for bit on CPU.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from benchmark.errors import BenchError
from legoeca import atomic
from legoeca.configdiff import differing_keys
from legoeca.executors import ExecutorConfig

from .cache import CachedExamples, prepare_cache
from .checkpoint import (
    build_model,
    load_checkpoint,
    make_checkpoint,
    pick_device,
    save_checkpoint,
    set_rng_state,
)
from .config import ScanetConfig
from .data import check_split
from .engine import EVAL_COLUMNS, Loop, batches_of, evaluate, train_one_epoch
from .loss import status_weights
from .schedule import lr_factor, optimiser_steps

LOG_COLUMNS = ("epoch", "train_loss", *EVAL_COLUMNS, "seconds", "data_wait_share")


@dataclass(frozen=True)
class TrainOptions:
    """One training run: data, config, run folder, epochs, seed, resume, and how it runs
    (device, precision, loader workers, where the prepared cache lives and who prepares it)."""

    data: Path
    config: ScanetConfig
    out: Path
    epochs: int | None = None
    seed: int = 0
    resume: bool = False
    progress: bool = True
    device: str = "auto"
    precision: str = "fp32"
    loader_workers: int = 0
    cache: Path | None = None
    prepare: ExecutorConfig | None = None


def manifest_sha256(folder: Path) -> str:
    """Checksum of a dataset's manifest.json (it lists every shard's sha256)."""
    from legoeca.shards import sha256_file

    path = Path(folder) / "manifest.json"
    if not path.is_file():
        raise BenchError(f"--data {folder}: no dataset there (no manifest.json)")
    return sha256_file(path)


def _check_same_config(config: ScanetConfig, state: dict, path: Path) -> None:
    saved = ScanetConfig.from_dict(state["config"], str(path)).to_dict()  # new keys filled in
    mine = config.to_dict()
    diff = differing_keys(saved, mine, ignore=("epochs",))
    if diff:
        raise BenchError(
            f"{path}: the checkpoint was trained with another config ({', '.join(diff)} differ)"
        )


def selection_score(row: dict, config: ScanetConfig) -> float:
    """How good an epoch's val row is for `best.pt` (higher is better): minus the val loss
    (`select: loss`, the reference code's), or the best val share of parts left correct over
    the policies and thresholds `tune` sweeps (`select: policy`, what the benchmark rewards)."""
    if config.select == "policy":
        return float(row["val_best_acc"])
    return -float(row["val_loss"])


def _seed_everything(seed: int, config: ScanetConfig, device: torch.device) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    if device.type == "cpu":  # pinned for determinism; on CUDA the CPU only feeds the GPU
        torch.set_num_threads(config.threads)
        torch.use_deterministic_algorithms(True, warn_only=True)


def train(opts: TrainOptions) -> list[dict]:
    """Run (or resume) training; return the per-epoch log rows."""
    config = opts.config
    device = pick_device(opts.device)
    loop = Loop(device, opts.precision, opts.loader_workers)
    data = Path(opts.data)
    checksum = manifest_sha256(data)
    for split in ("train", "val"):
        check_split(data, split)
    out = Path(opts.out)
    last = out / "last.pt"
    state = None
    if opts.resume:
        state = load_checkpoint(last)
        _check_same_config(config, state, last)
        if state["dataset"]["manifest_sha256"] != checksum:
            raise BenchError(f"{last}: the checkpoint was trained on another dataset than {data}")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cache = prepare_cache(data, config, opts.cache, opts.prepare, opts.progress)
    prepare_seconds = time.perf_counter() - t0
    _seed_everything(opts.seed, config, device)
    model, _ = build_model(config)
    model.to(device)
    optimiser = torch.optim.AdamW(
        model.parameters(), lr=config.lr, weight_decay=config.weight_decay
    )
    history: list[dict] = []
    best = -math.inf
    start = 0
    seed = opts.seed
    if state is not None:
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimizer"])
        history = list(state["history"])
        best = float(state.get("best_score", -float(state["best_val_loss"])))
        start = int(state["epoch"]) + 1
        set_rng_state(state["rng"], device)
        seed = int(state["seed"])
    epochs = opts.epochs if opts.epochs is not None else config.epochs
    train_ds = CachedExamples(cache.folder, "train")
    val_ds = CachedExamples(cache.folder, "val")
    counts = [int(c) for c in train_ds.status_counts(4)]
    weight = status_weights(config, counts)
    meta = {
        "folder": str(data),
        "manifest_sha256": checksum,
        "part_crop": _part_crop(data),
        "train_examples": len(train_ds),
        "val_examples": len(val_ds),
        "status_counts": counts,
    }
    batches = len(batches_of(len(train_ds), config.batch_size, None))
    steps = optimiser_steps(batches, config.accumulate)
    run = {
        "device": device.type,
        "precision": opts.precision,
        "loader_workers": opts.loader_workers,
        "prepare_seconds": prepare_seconds,
    }
    for epoch in range(start, epochs):
        t0 = time.perf_counter()
        stats = train_one_epoch(
            model,
            optimiser,
            train_ds,
            config,
            loop,
            seed * 1_000_003 + epoch,
            f"epoch {epoch + 1}/{epochs}",
            opts.progress,
            lr_at=lambda k, e=epoch: config.lr * lr_factor(config, e * steps + k, steps, epochs),
            status_weight=weight,
        )
        row = {"epoch": epoch + 1, "train_loss": stats.loss}
        row.update(evaluate(model, val_ds, config, loop, weight))
        row["seconds"] = time.perf_counter() - t0
        row["data_wait_share"] = stats.data_wait / max(stats.seconds, 1e-9)
        history.append(row)
        write_log(out, history)
        score = selection_score(row, config)
        improved = score > best
        best = max(best, score)
        ckpt = make_checkpoint(
            model, optimiser, config, epoch, seed, history, best, meta, device, run
        )
        save_checkpoint(last, ckpt)
        if improved:
            save_checkpoint(out / "best.pt", ckpt)
        plot_curves(out, history)
    return history


def _part_crop(folder: Path) -> int:
    from legoeca.shards import read_manifest

    return int(read_manifest(folder).config.get("part_crop", 128))


def write_log(out: Path, history: list[dict]) -> None:
    """RUN/log.csv: one row per epoch (LOG_COLUMNS)."""
    with atomic.writing(out / "log.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=LOG_COLUMNS)
        w.writeheader()
        for row in history:
            w.writerow(
                {
                    k: (f"{row[k]:.6g}" if isinstance(row.get(k), float) else row.get(k, ""))
                    for k in LOG_COLUMNS
                }
            )


def plot_curves(out: Path, history: list[dict]) -> None:
    """RUN/curves.png: losses (left) and val accuracies (right) per epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for key in ("train_loss", "val_loss"):
        a.plot(ep, [r[key] for r in history], marker="o", label=key)
    a.set_xlabel("epoch")
    a.set_title("loss")
    a.legend()
    for key in EVAL_COLUMNS[1:]:
        b.plot(ep, [r[key] for r in history], marker="o", label=key.removeprefix("val_"))
    b.set_xlabel("epoch")
    b.set_ylim(0, 1)
    b.set_title("validation")
    b.legend(fontsize=7)
    fig.tight_layout()
    with atomic.writing(out / "curves.png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)

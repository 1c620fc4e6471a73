"""Train SCANet on a generated dataset (docs/SCANET.md): `legoeca-bench train scanet ...`.

Each epoch: a seeded shuffle of the train split, AdamW with gradient accumulation, then the
val split (losses, status accuracy next to the majority-class share, position (SimCC argmax,
best seat) and rotation accuracy on the parts that are wrong there, and the share of parts the
policies leave correct, next to the assembler's share).
`RUN/log.csv`, `RUN/curves.png` and `RUN/last.pt` are rewritten after every epoch (the
checkpoint atomically), `RUN/best.pt` when the val loss is the lowest so far. `--resume`
continues from `RUN/last.pt` bit for bit on CPU.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from benchmark.errors import BenchError
from legoeca.assembly import STATUSES, Pose, pose_status
from legoeca.parts import default_catalog

from .config import ScanetConfig
from .data import PartTable, ScanetDataset, check_split, collate
from .loss import scanet_loss
from .model import Scanet
from .policy import POLICIES, best_position, best_seat, correct_part, part_heads

CHECKPOINT_FORMAT = "legoeca-scanet"
CHECKPOINT_VERSION = 4  # 2: reference points, relative position head; 3: seat head; 4: colour blur
LOG_COLUMNS = (
    "epoch",
    "train_loss",
    "val_loss",
    "val_status_acc",
    "val_majority_acc",
    "val_position_acc_wrong",
    "val_rotation_acc_wrong",
    "val_seat_acc_wrong",
    "val_policy_acc",
    "val_seat_check_acc",
    "val_seats_policy_acc",
    "val_assembler_acc",
    "seconds",
)


@dataclass(frozen=True)
class TrainOptions:
    """One training run: data folder, config, run folder, epochs, seed, resume, device."""

    data: Path
    config: ScanetConfig
    out: Path
    epochs: int | None = None
    seed: int = 0
    resume: bool = False
    progress: bool = True
    device: str | None = None  # None: CUDA when present, else CPU


def pick_device(name: str | None = None) -> torch.device:
    """`name`, or CUDA when present, else CPU."""
    if name is not None:
        return torch.device(name)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def manifest_sha256(folder: Path) -> str:
    """Checksum of a dataset's manifest.json (it lists every shard's sha256)."""
    path = Path(folder) / "manifest.json"
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise BenchError(f"--data {folder}: no dataset there ({exc.strerror})") from None


def versions() -> dict:
    from legoeca.shards.manifest import legoeca_version

    return {
        "legoeca": legoeca_version(),
        "torch": str(torch.__version__),
        "python": platform.python_version(),
    }


# ---------------------------------------------------------------------- checkpoints
def save_checkpoint(path: Path, state: dict) -> None:
    """Write a checkpoint atomically (temporary file, fsync, rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_checkpoint(path: Path | str) -> dict:
    """A SCANet checkpoint; a missing, unreadable or foreign file is a one-line BenchError."""
    path = Path(path)
    if not path.is_file():
        raise BenchError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise BenchError(
            f"{path}: not a readable SCANet checkpoint ({type(exc).__name__})"
        ) from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise BenchError(f"{path}: not a SCANet checkpoint")
    if state.get("format_version") != CHECKPOINT_VERSION:
        raise BenchError(
            f"{path}: SCANet checkpoint version {state.get('format_version')}, "
            f"expected {CHECKPOINT_VERSION}"
        )
    return state


def config_of(state: dict, source: str) -> ScanetConfig:
    return ScanetConfig.from_dict(state["config"], f"{source} config")


def build_model(config: ScanetConfig) -> tuple[Scanet, PartTable]:
    table = PartTable(default_catalog(), config.part_pool)
    return Scanet(config, table), table


def load_model(path: Path | str, device: torch.device | None = None) -> tuple[Scanet, dict]:
    """The trained model of a checkpoint (eval mode, on `device`) and the checkpoint dict."""
    state = load_checkpoint(path)
    model, _ = build_model(config_of(state, str(path)))
    model.load_state_dict(state["model"])
    return model.to(device or pick_device()).eval(), state


def _check_same_config(config: ScanetConfig, state: dict, path: Path) -> None:
    saved = dict(state["config"])
    mine = config.to_dict()
    diff = sorted(
        k for k in set(saved) | set(mine) if k != "epochs" and saved.get(k) != mine.get(k)
    )
    if diff:
        raise BenchError(
            f"{path}: the checkpoint was trained with another config ({', '.join(diff)} differ)"
        )


# ---------------------------------------------------------------------- evaluation
def _move(batch: dict, device: torch.device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def _autocast(device: torch.device):
    if device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return torch.autocast("cpu", enabled=False)


@torch.no_grad()
def evaluate(model: Scanet, dataset, config: ScanetConfig, device: torch.device) -> dict:
    """Val losses and accuracies of the last decoder layer (module docstring)."""
    model.eval()
    catalog = default_catalog()
    ids = dataset.table.ids
    losses, n_batches = 0.0, 0
    counts = dict.fromkeys(STATUSES, 0)
    keys = ("status", "pos", "pos_n", "seat", "rot", "rot_n", *POLICIES, "asm")
    hit = dict.fromkeys(keys, 0)
    for start in range(0, len(dataset), config.batch_size):
        batch = collate(
            [dataset[i] for i in range(start, min(start + config.batch_size, len(dataset)))]
        )
        batch = _move(batch, device)
        with _autocast(device):
            outputs = model(batch)
        losses += float(scanet_loss(outputs, batch, config)["loss"])
        n_batches += 1
        last = {k: v.float().softmax(-1).cpu().numpy() for k, v in outputs[-1].items()}
        mask = batch["part_mask"].cpu().numpy()
        cpu = {
            k: batch[k].cpu().numpy()
            for k in (
                "status",
                "rotation",
                "position",
                "predicted",
                "correct",
                "part_type",
                "seats",
                "seat_mask",
            )
        }
        for b, p in zip(*np.nonzero(mask), strict=True):
            heads = part_heads(last, cpu["seats"], cpu["seat_mask"], b, p)
            truth = int(cpu["status"][b, p])
            part = catalog[ids[int(cpu["part_type"][b, p])]]
            current = Pose.from_list(cpu["predicted"][b, p].tolist())
            correct = Pose.from_list(cpu["correct"][b, p].tolist())
            counts[STATUSES[truth]] += 1
            hit["status"] += int(np.argmax(heads.status)) == truth
            hit["asm"] += truth == 0
            if STATUSES[truth] in ("position", "both"):
                hit["pos_n"] += 1
                hit["pos"] += best_position(heads) == tuple(int(v) for v in cpu["position"][b, p])
                seat = best_seat(part, current, heads, STATUSES[truth])
                hit["seat"] += seat is not None and pose_status(part, seat, correct) in (
                    "correct",
                    "rotation",
                )
            if STATUSES[truth] in ("rotation", "both"):
                hit["rot_n"] += 1
                hit["rot"] += int(np.argmax(heads.rotation)) == int(cpu["rotation"][b, p])
            for policy in POLICIES:
                _, pose = correct_part(part, current, heads, policy=policy)
                hit[policy] += pose_status(part, pose, correct) == "correct"
    n = max(sum(counts.values()), 1)
    return {
        k: float(v)
        for k, v in {
            "val_loss": losses / max(n_batches, 1),
            "val_status_acc": hit["status"] / n,
            "val_majority_acc": max(counts.values()) / n,
            "val_position_acc_wrong": hit["pos"] / hit["pos_n"] if hit["pos_n"] else math.nan,
            "val_rotation_acc_wrong": hit["rot"] / hit["rot_n"] if hit["rot_n"] else math.nan,
            "val_seat_acc_wrong": hit["seat"] / hit["pos_n"] if hit["pos_n"] else math.nan,
            "val_policy_acc": hit["paper"] / n,
            "val_seat_check_acc": hit["seat-check"] / n,
            "val_seats_policy_acc": hit["seats"] / n,
            "val_assembler_acc": hit["asm"] / n,
        }.items()
    }


# ---------------------------------------------------------------------- training
def _seed_everything(seed: int, config: ScanetConfig, device: torch.device) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    torch.set_num_threads(config.threads)
    if device.type == "cpu":
        torch.use_deterministic_algorithms(True, warn_only=True)


def train(opts: TrainOptions) -> list[dict]:
    """Run (or resume) training; return the per-epoch log rows."""
    config = opts.config
    device = pick_device(opts.device)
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
    _seed_everything(opts.seed, config, device)
    model, table = build_model(config)
    model.to(device)
    optimiser = torch.optim.AdamW(
        model.parameters(), lr=config.lr, weight_decay=config.weight_decay
    )
    history: list[dict] = []
    best = math.inf
    start = 0
    if state is not None:
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimizer"])
        history = list(state["history"])
        best = float(state["best_val_loss"])
        start = int(state["epoch"]) + 1
        torch.set_rng_state(state["rng"])
        seed = int(state["seed"])
    else:
        seed = opts.seed
    epochs = opts.epochs if opts.epochs is not None else config.epochs
    train_ds = ScanetDataset(data, "train", config, table)
    val_ds = ScanetDataset(data, "val", config, table)
    meta = {
        "folder": str(data),
        "manifest_sha256": checksum,
        "part_crop": _part_crop(data),
        "train_examples": len(train_ds),
        "val_examples": len(val_ds),
    }
    for epoch in range(start, epochs):
        t0 = time.perf_counter()
        train_loss = _train_epoch(
            model, optimiser, train_ds, config, device, seed, epoch, epochs, opts.progress
        )
        row = {"epoch": epoch + 1, "train_loss": train_loss}
        row.update(evaluate(model, val_ds, config, device))
        row["seconds"] = time.perf_counter() - t0
        history.append(row)
        write_log(out, history)
        improved = row["val_loss"] < best
        best = min(best, row["val_loss"])
        ckpt = make_checkpoint(model, optimiser, config, epoch, seed, history, best, meta)
        save_checkpoint(last, ckpt)
        if improved:
            save_checkpoint(out / "best.pt", ckpt)
        plot_curves(out, history)
    return history


def make_checkpoint(
    model: Scanet,
    optimiser: torch.optim.Optimizer,
    config: ScanetConfig,
    epoch: int,
    seed: int,
    history: list[dict],
    best: float,
    dataset: dict,
) -> dict:
    """Everything a checkpoint holds: model, optimiser, config, progress, dataset, versions."""
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "config": config.to_dict(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": optimiser.state_dict(),
        "epoch": epoch,
        "seed": seed,
        "history": history,
        "best_val_loss": best,
        "dataset": dataset,
        "versions": versions(),
        "rng": torch.get_rng_state(),
    }


def _part_crop(folder: Path) -> int:
    from legoeca.shards import read_manifest

    return int(read_manifest(folder).config.get("part_crop", 128))


def _train_epoch(model, optimiser, dataset, config, device, seed, epoch, epochs, progress) -> float:
    from tqdm import tqdm

    model.train()
    gen = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    order = torch.randperm(len(dataset), generator=gen).tolist()
    batches = [order[i : i + config.batch_size] for i in range(0, len(order), config.batch_size)]
    total, seen = 0.0, 0
    bar = tqdm(
        batches,
        desc=f"epoch {epoch + 1}/{epochs}",
        unit="batch",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    optimiser.zero_grad(set_to_none=True)
    for i, idx in enumerate(bar):
        batch = _move(collate([dataset[k] for k in idx]), device)
        with _autocast(device):
            loss = scanet_loss(model(batch), batch, config)["loss"]
        (loss / config.accumulate).backward()
        if (i + 1) % config.accumulate == 0 or i + 1 == len(batches):
            optimiser.step()
            optimiser.zero_grad(set_to_none=True)
        total += float(loss.detach()) * len(idx)
        seen += len(idx)
        bar.set_postfix(loss=f"{total / seen:.3f}")
    bar.close()
    return total / max(seen, 1)


def write_log(out: Path, history: list[dict]) -> None:
    """RUN/log.csv: one row per epoch (LOG_COLUMNS)."""
    tmp = out / "log.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=LOG_COLUMNS)
        w.writeheader()
        for row in history:
            w.writerow(
                {k: (f"{row[k]:.6g}" if isinstance(row[k], float) else row[k]) for k in LOG_COLUMNS}
            )
    os.replace(tmp, out / "log.csv")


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
    for key in LOG_COLUMNS[3:-1]:  # all but the seconds
        b.plot(ep, [r[key] for r in history], marker="o", label=key.removeprefix("val_"))
    b.set_xlabel("epoch")
    b.set_ylim(0, 1)
    b.set_title("validation")
    b.legend(fontsize=7)
    fig.tight_layout()
    tmp = out / "curves.tmp.png"
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, out / "curves.png")

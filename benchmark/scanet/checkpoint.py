"""SCANet checkpoints: the device and precision a run uses, atomic save, checked load, and the
model a checkpoint holds (docs/models/scanet.md, "Checkpoints"). The corrector needs only this
module, never the trainer."""

from __future__ import annotations

import contextlib
import platform
from pathlib import Path

import torch

from benchmark.errors import BenchError
from legoeca import atomic
from legoeca.parts import default_catalog

from .config import ScanetConfig
from .data import PartTable
from .model import Scanet

CHECKPOINT_FORMAT = "legoeca-scanet"
CHECKPOINT_VERSION = 4  # 2: reference points, relative position head; 3: seat head; 4: colour blur
DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("fp32", "bf16")


def pick_device(name: str | None = "auto") -> torch.device:
    """`cpu` or `cuda` as asked; `auto` (or None): CUDA when present, else CPU. Asking for CUDA
    where there is none is a one-line BenchError."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in DEVICES:
        raise BenchError(f"--device {name!r}: use one of {', '.join(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        raise BenchError("--device cuda: torch sees no CUDA device here")
    return torch.device(name)


def autocast(device: torch.device, precision: str = "fp32"):
    """The autocast context of a precision: bf16 autocast on the device, or plain fp32."""
    if precision not in PRECISIONS:
        raise BenchError(f"--precision {precision!r}: use one of {', '.join(PRECISIONS)}")
    if precision == "bf16":
        return torch.autocast(device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def versions() -> dict:
    """The versions a checkpoint records."""
    from legoeca.shards import legoeca_version

    return {
        "legoeca": legoeca_version(),
        "torch": str(torch.__version__),
        "python": platform.python_version(),
    }


def rng_state(device: torch.device) -> dict:
    """Every RNG a training step draws from: torch's CPU generator, and CUDA's on CUDA."""
    state = {"cpu": torch.get_rng_state()}
    if device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict, device: torch.device) -> None:
    """Restore `rng_state` (a checkpoint of an older run holds the CPU state alone)."""
    if isinstance(state, torch.Tensor):
        state = {"cpu": state}
    torch.set_rng_state(state["cpu"])
    if device.type == "cuda" and "cuda" in state:
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(path: Path, state: dict) -> None:
    """Write a checkpoint atomically (temporary file, fsync, rename)."""
    with atomic.writing(path, fsync=True) as tmp, open(tmp, "wb") as f:
        torch.save(state, f)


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
    """The config a checkpoint was trained with."""
    return ScanetConfig.from_dict(state["config"], f"{source} config")


def build_model(config: ScanetConfig) -> tuple[Scanet, PartTable]:
    """A fresh model for `config`, and the part table it was built from."""
    table = PartTable(default_catalog(), config.part_pool)
    return Scanet(config, table), table


def load_model(path: Path | str, device: torch.device | None = None) -> tuple[Scanet, dict]:
    """The trained model of a checkpoint (eval mode, on `device`) and the checkpoint dict."""
    state = load_checkpoint(path)
    model, _ = build_model(config_of(state, str(path)))
    model.load_state_dict(state["model"])
    return model.to(device or pick_device()).eval(), state


def make_checkpoint(
    model: Scanet,
    optimiser: torch.optim.Optimizer | None,
    config: ScanetConfig,
    epoch: int,
    seed: int,
    history: list[dict],
    best: float,
    dataset: dict,
    device: torch.device | None = None,
    run: dict | None = None,
) -> dict:
    """Everything a checkpoint holds: model, optimiser (None for weights that only ship),
    config, progress, dataset, how it ran (device, precision, loader), versions, RNG states."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "config": config.to_dict(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "epoch": epoch,
        "seed": seed,
        "history": history,
        "best_score": best,  # train.selection_score of best.pt's epoch
        "best_val_loss": min((float(r["val_loss"]) for r in history), default=float("inf")),
        "dataset": dataset,
        "run": dict(run or {}),
        "versions": versions(),
        "rng": rng_state(device or torch.device("cpu")),
    }
    if optimiser is not None:
        state["optimizer"] = optimiser.state_dict()
    return state

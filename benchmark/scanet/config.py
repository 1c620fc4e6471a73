"""SCANet's configuration: network sizes and training settings, read from a JSON file.

`configs/small.json` (CPU-sized), `configs/paper.json` (the published sizes), `configs/tiny.json`
and the ablation configs (`small-wo-ar`, ...) ship with the package; any other JSON file with
the same keys works (docs/models/scanet.md lists them).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from benchmark.errors import BenchError

CONFIG_DIR = Path(__file__).parent / "configs"
GRID = 130  # occupancy cells per axis, and position bins per axis (docs/models/scanet.md)
PART_GRID = 64  # a part's own 65³ voxel grid (legoeca.assembly.part_grid), cut to 64³
CHOICES = {
    "query_voxels": ("yaw", "canonical", "posed"),
    "part_code": ("mean", "concat"),
    "positions": ("input", "every-layer"),
    "status_weighting": ("none", "balanced", "share"),
    "rotation_seat": ("assembler", "true"),
    "select": ("loss", "policy"),
    "schedule": ("constant", "step", "cosine"),
}


@dataclass(frozen=True)
class ScanetConfig:
    """Every size of the network and every training setting (docs/models/scanet.md)."""

    image_size: int = 128  # model input side (manual image and assembly render)
    crop_size: int = 64  # side the part images are resized to
    voxel_pool: int = 5  # occupancy 130³ max-pooled by this factor (must divide 130)
    project_stride: int = 8  # shape features are projected at image_size / this, then upsampled
    shape_channels: int = 8
    shape_layers: int = 2
    part_pool: int = 4  # part voxel grids 64³ max-pooled by this factor (must divide 64)
    part_code_dim: int = 32  # part-type codes joined at the hourglass bottleneck
    part_encoder: tuple[int, ...] = (8, 16)  # 3-D conv widths of both part-voxel encoders
    stem: int = 24
    hourglass: tuple[int, ...] = (32, 48, 64)
    stacks: int = 1
    feature_dim: int = 32  # C1: hourglass output channels
    d_model: int = 64  # C2: tokens and queries; C3 = d_model / 2
    heads: int = 4
    encoder_layers: int = 2
    decoder_layers: int = 2
    ffn: int = 128
    dropout: float = 0.1
    resnet_widths: tuple[int, ...] = (16, 32, 64)
    resnet_blocks: tuple[int, ...] = (1, 1, 1)
    max_seats: int = 512  # seats scored per part (the most-voted; docs/models/scanet.md)
    colour_blur: int = 9  # box filter (full-size pixels, odd) before seat colours are read
    # Table 2's ablations (docs/models/scanet.md "Ablations"): False removes that part of the
    # network
    assembly_branch: bool = True  # the Assemble-Shape branch (render and shape after); w.o. AR
    image_encoder: bool = True  # the query's 2-D image encoder of the part's crop; w.o. IM
    pose_encoder: bool = True  # the query's 6-D pose MLP; w.o. 6D
    # fidelity switches (docs/models/scanet.md "Deviations"); the defaults keep the `small` model
    query_voxels: str = "yaw"  # the query's part voxels: "yaw", "canonical" or "posed" (R and T)
    part_code: str = "mean"  # the bottleneck's part-type code: "mean" or "concat" (unique types)
    part_types: int = 5  # type slots of "concat" (the reference's 5)
    positions: str = "input"  # the sine encodings: "input" (added once) or "every-layer" (DETR's)
    # the recipe's mends (docs/models/scanet.md "Deviations"); the defaults keep the recipe the
    # shipped weights were trained with, and `paper` keeps the paper's
    status_evidence: bool = False  # the status head also reads the assembler pose's seat evidence
    rotation_seat: str = "assembler"  # seat target of a rotation-only error: row 0, or the true yaw
    # training
    lr: float = 1e-3
    weight_decay: float = 1e-4
    batch_size: int = 8
    accumulate: int = 1
    epochs: int = 10
    alpha: float = 1.0  # position loss weight
    beta: float = 1.0  # rotation loss weight
    gamma: float = 0.5  # status loss weight
    delta: float = 1.0  # seat loss weight
    status_weighting: str = "none"  # status classes: unweighted, "balanced" or to a correct "share"
    status_correct_share: float = 0.4  # the correct share "share" weights the train split to
    select: str = "loss"  # best.pt: the lowest val loss, or the best val "policy" accuracy
    warmup: int = 0  # optimiser steps of linear learning-rate warm-up
    schedule: str = "constant"  # after warm-up: "constant", "step" (x lr_decay) or "cosine" (to 0)
    lr_drop: int = 0  # "step": the epochs after which the rate is multiplied by lr_decay
    lr_decay: float = 0.1
    clip: float = 0.0  # gradient-norm clipping (0: none)
    threads: int = 2  # torch CPU threads (fixed, for determinism)

    def __post_init__(self) -> None:
        for name in ("part_encoder", "hourglass", "resnet_widths", "resnet_blocks"):
            object.__setattr__(self, name, tuple(int(v) for v in getattr(self, name)))
        problems = []
        if GRID % self.voxel_pool:
            problems.append(f"voxel_pool {self.voxel_pool} does not divide {GRID}")
        if PART_GRID % self.part_pool:
            problems.append(f"part_pool {self.part_pool} does not divide {PART_GRID}")
        side = 4 * 2 ** (len(self.hourglass) - 1)
        for need in (side, 16, self.project_stride):
            if self.image_size % need:
                problems.append(f"image_size {self.image_size} is not a multiple of {need}")
        if self.d_model % 4 or self.d_model % self.heads:
            problems.append(f"d_model {self.d_model} must be a multiple of 4 and of heads")
        if len(self.resnet_widths) != len(self.resnet_blocks):
            problems.append("resnet_widths and resnet_blocks differ in length")
        if self.colour_blur < 1 or self.colour_blur % 2 == 0:
            problems.append(f"colour_blur {self.colour_blur} must be an odd number >= 1")
        if self.max_seats < 1:
            problems.append(f"max_seats {self.max_seats} must be >= 1")
        for name in ("assembly_branch", "image_encoder", "pose_encoder"):
            if not isinstance(getattr(self, name), bool):
                problems.append(f"{name} {getattr(self, name)!r} must be true or false")
        for name, allowed in CHOICES.items():
            if getattr(self, name) not in allowed:
                problems.append(f"{name} {getattr(self, name)!r} is not one of {allowed}")
        if not isinstance(self.status_evidence, bool):
            problems.append(f"status_evidence {self.status_evidence!r} must be true or false")
        if not 0.0 < self.status_correct_share < 1.0:
            problems.append(f"status_correct_share {self.status_correct_share} must be in (0, 1)")
        if self.warmup < 0 or self.lr_drop < 0 or self.clip < 0 or self.lr_decay <= 0:
            problems.append("warmup, lr_drop and clip must be >= 0 and lr_decay > 0")
        if self.schedule == "step" and self.lr_drop < 1:
            problems.append("schedule 'step' needs lr_drop >= 1 (the epoch of the drop)")
        if self.part_types < 1:
            problems.append(f"part_types {self.part_types} must be >= 1")
        if len(self.hourglass) < 2 or self.stacks < 1 or self.decoder_layers < 1:
            problems.append("need >= 2 hourglass dims, >= 1 stack, >= 1 decoder layer")
        if problems:
            raise BenchError("SCANet config: " + "; ".join(problems))

    @property
    def voxel_side(self) -> int:
        return GRID // self.voxel_pool

    @property
    def part_side(self) -> int:
        return PART_GRID // self.part_pool

    def to_dict(self) -> dict:
        return {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "config") -> ScanetConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise BenchError(f"{source}: unknown SCANet config keys {unknown}")
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise BenchError(f"{source}: {exc}") from None


def config_names() -> list[str]:
    """The shipped configs' names (`configs/*.json`), sorted."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.json"))


def load_config(name_or_path: str) -> ScanetConfig:
    """A shipped config by name (`small`, `paper`, `tiny`: a smoke test that trains in seconds
    and learns nothing, and the ablations), or a JSON file path; a bad one is a one-line
    BenchError."""
    path = CONFIG_DIR / f"{name_or_path}.json"
    if not path.is_file():
        path = Path(name_or_path)
    if not path.is_file():
        names = ", ".join(config_names())
        raise BenchError(f"SCANet config {name_or_path!r}: not one of {names}, nor a JSON file")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise BenchError(f"SCANet config {path}: {exc}") from None
    if not isinstance(data, dict):
        raise BenchError(f"SCANet config {path}: expected a JSON object")
    return ScanetConfig.from_dict(data, str(path))

"""The generate config, defined once: `GenerateConfig`, which of its settings are run-only, the
one filter to its content part, and its command-line text (`--steps`, `--noise`, the whole
`legoeca generate` command a dataset card shows; docs/reference/shards.md, "Dataset card").

The content part decides every byte of a dataset; the run-only part (`RUN_ONLY`) says how to
make it (workers, GL backend) and may differ between a run, its resume and the parts of a
merge. A leaf of the generation modules: `generate`, `card` and `shards.merge` import it.
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass, field, fields

from .errors import UserError
from .manual import ManualConfig
from .noise import NoiseConfig
from .seeds import DEFAULT_SPLITS

PAPER_MANUALS = 1429
#: the run-only settings of a generate config: they change no byte of the data
RUN_ONLY = ("workers", "backend")


#: the most manuals a shard holds when --shard-size is not given
MAX_DEFAULT_SHARD = 16
#: the default shard size splits a run into at least this many shards, until shards are full
DEFAULT_MIN_SHARDS = 32


def default_shard_size(manuals: int) -> int:
    """The shard size when none is given: a function of the manual count only, never of the
    workers, so the bytes stay a pure function of seed and config; enough shards that a small
    run keeps every worker busy (8 manuals: 8 shards of 1), 16 manuals from 481 manuals on
    (docs/reference/shards.md, "Shard size")."""
    return max(1, min(MAX_DEFAULT_SHARD, math.ceil(manuals / DEFAULT_MIN_SHARDS)))


def content_config(config: dict) -> dict:
    """A config dict (``GenerateConfig.to_dict``, a manifest's ``config``) without its run-only
    settings: what must match for a resume or a merge, and what a card states."""
    return {k: v for k, v in config.items() if k not in RUN_ONLY}


@dataclass(frozen=True)
class GenerateConfig:
    """Everything that decides a dataset's content, plus how to run it (workers, backend)."""

    manuals: int = PAPER_MANUALS
    seed: int = 0
    #: manuals per shard; None: :func:`default_shard_size` of the manuals (recorded resolved)
    shard_size: int | None = None
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    manual: ManualConfig = field(default_factory=ManualConfig)
    splits: tuple[float, float, float] = DEFAULT_SPLITS  # train / val / test, by manual
    part_crop: int = 128  # side of each part image, pixels
    assembler: str = "default"  # a plug-in spec (legoeca.plugins): name, module:attr, entry point
    #: the assembler's declared options (`-o KEY=VALUE`), checked by the CLI
    assembler_options: dict = field(default_factory=dict)
    workers: int = 1  # run-only (RUN_ONLY)
    backend: str | None = None  # run-only: offscreen GL backend; None = automatic

    def __post_init__(self) -> None:
        if self.manuals < 1:
            raise UserError(f"--manuals must be at least 1, got {self.manuals}")
        if self.shard_size is None:
            object.__setattr__(self, "shard_size", default_shard_size(self.manuals))
        if self.shard_size < 1:
            raise UserError(f"--shard-size must be at least 1, got {self.shard_size}")
        if self.workers < 1:
            raise UserError(f"--workers must be at least 1, got {self.workers}")
        if self.seed < 0:
            raise UserError(f"--seed must be non-negative, got {self.seed}")
        if self.part_crop < 8:
            raise UserError(f"part crop must be at least 8 pixels, got {self.part_crop}")
        s = tuple(float(v) for v in self.splits)
        if len(s) != 3 or min(s) < 0 or not math.isclose(sum(s), 1.0, abs_tol=1e-9):
            raise UserError(
                f"split fractions {list(self.splits)} must be 3 non-negative numbers summing to 1"
            )
        object.__setattr__(self, "splits", s)

    @property
    def n_shards(self) -> int:
        return math.ceil(self.manuals / self.shard_size)

    def shard_manuals(self, shard: int) -> range:
        """The manual indices shard `shard` holds."""
        return range(shard * self.shard_size, min((shard + 1) * self.shard_size, self.manuals))

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["noise"] = self.noise.to_dict()
        d["manual"] = self.manual.to_dict()
        d["splits"] = list(self.splits)
        if not d["assembler_options"]:  # absent when none: older datasets still match
            del d["assembler_options"]
        return d

    def content_dict(self) -> dict:
        """The config without run-only settings (:func:`content_config`)."""
        return content_config(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict) -> GenerateConfig:
        d = dict(d)
        d["noise"] = NoiseConfig.from_dict(d["noise"])
        d["manual"] = ManualConfig.from_dict(d["manual"])
        d["splits"] = tuple(d["splits"])
        return cls(**d)


# ---------------------------------------------------------------------- command-line text
def parse_steps(text: str | None) -> dict:
    """`MIN-MAX` (or `N`) steps per manual as ManualConfig keywords; UserError if malformed."""
    if text is None:
        return {}
    lo, sep, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi if sep else lo)
    except ValueError:
        raise UserError(f"--steps {text!r}: use MIN-MAX, e.g. 15-40") from None
    if not 1 <= a <= b:
        raise UserError(f"--steps {text!r}: need 1 <= MIN <= MAX")
    return {"min_steps": a, "max_steps": b, "mean_steps": (a + b) / 2}


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def noise_text(noise: dict) -> str:
    """A ``--noise`` text for a NoiseConfig dict (``NoiseConfig.parse`` reads it back)."""
    if noise.get("levels"):
        sigma = "/".join(_num(v) for v in noise["levels"])
    elif noise["sigma_min"] == noise["sigma_max"]:
        sigma = _num(noise["sigma_min"])
    else:
        sigma = f"{_num(noise['sigma_min'])}-{_num(noise['sigma_max'])}"
    parts = [f"sigma={sigma}"]
    if noise["mean"]:
        parts.append(f"mean={_num(noise['mean'])}")
    lo, hi = noise["copies_min"], noise["copies_max"]
    parts.append(f"copies={lo}" if lo == hi else f"copies={lo}-{hi}")
    if noise.get("per", "step") != "step":
        parts.append(f"per={noise['per']}")
    return f"{noise['model']}:{','.join(parts)}"


def generate_command(config: dict) -> str | None:
    """The ``legoeca generate`` command that makes exactly this config's content (any
    ``--workers``), or None when the config has settings the command line cannot give."""
    content = content_config(config)
    m = content["manual"]
    steps = f"{m['min_steps']}-{m['max_steps']}"
    flags = {
        "--manuals": content["manuals"],
        "--seed": content["seed"],
        "--shard-size": content["shard_size"],
        "--noise": noise_text(content["noise"]),
        "--assembler": content["assembler"],
        "--image-size": m["image_size"],
        "--part-crop": content["part_crop"],
    }
    args = ["legoeca", "generate", *(x for k, v in flags.items() for x in (k, str(v)))]
    default = ManualConfig(image_size=m["image_size"])
    manual = default
    if (m["min_steps"], m["max_steps"]) != (default.min_steps, default.max_steps):
        args += ["--steps", steps]
        manual = ManualConfig(image_size=m["image_size"], **parse_steps(steps))
    try:
        rebuilt = GenerateConfig(
            manuals=content["manuals"],
            seed=content["seed"],
            shard_size=content["shard_size"],
            noise=NoiseConfig.parse(noise_text(content["noise"])),
            manual=manual,
            assembler=content["assembler"],
            assembler_options=content.get("assembler_options", {}),
            part_crop=content["part_crop"],
        )
    except (UserError, ValueError, KeyError):
        return None
    if rebuilt.content_dict() != content:
        return None
    for key, value in content.get("assembler_options", {}).items():
        args += ["-o", f"{key}={value}"]
    return shlex.join(args) + " --out DIR"

"""`manifest.json`: what a dataset folder holds, written atomically after every finished shard."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from .. import atomic
from ..errors import UserError
from .schema import MANIFEST, SCHEMA_VERSION


def legoeca_version() -> str:
    """The installed legoeca version (recorded so a dataset names the code that made it)."""
    try:
        return version("legoeca")
    except PackageNotFoundError:
        return "unknown"


@dataclass
class ShardEntry:
    """One finished shard: its file, which manuals it holds, its counts and checksum."""

    index: int
    file: str
    first_manual: int
    manuals: int
    steps: int
    examples: int
    sha256: str
    statuses: dict[str, int] = field(default_factory=dict)  # part counts per status
    all_correct: int = 0  # examples whose parts are all correct


@dataclass
class Manifest:
    """The dataset: schema and code versions, full config, master seed, and finished shards."""

    config: dict
    seed: int
    shards_total: int
    shards: list[ShardEntry] = field(default_factory=list)
    schema_version: int = SCHEMA_VERSION
    legoeca_version: str = field(default_factory=legoeca_version)

    @property
    def complete(self) -> bool:
        return len(self.shards) == self.shards_total

    @property
    def examples(self) -> int:
        return sum(s.examples for s in self.shards)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["shards"] = sorted(d["shards"], key=lambda s: s["index"])
        d["complete"] = self.complete
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Manifest:
        return cls(
            config=d["config"],
            seed=int(d["seed"]),
            shards_total=int(d["shards_total"]),
            shards=[ShardEntry(**s) for s in d["shards"]],
            schema_version=int(d["schema_version"]),
            legoeca_version=str(d.get("legoeca_version", "unknown")),
        )

    def write(self, folder: Path) -> None:
        """Write `manifest.json` atomically (temporary file, then rename)."""
        text = json.dumps(self.to_dict(), indent=1, sort_keys=True) + "\n"
        atomic.write_text(Path(folder) / MANIFEST, text)


def read_manifest(folder: Path) -> Manifest:
    """The manifest of a dataset folder; UserError if it is missing or unreadable."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        raise UserError(f"{path}: no manifest (not a legoeca dataset folder?)")
    try:
        return Manifest.from_dict(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{path}: unreadable manifest ({type(exc).__name__}: {exc})") from None

"""Read a dataset folder shard by shard: manuals, and examples whose images and voxels load
only when asked (memory stays flat however large the dataset)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..assembly import STATUSES, Pose
from ..errors import UserError
from ..manual import Manual
from .manifest import Manifest, read_manifest
from .schema import READABLE_VERSIONS, SPLITS, pose_from_row, unpack_occupancy


class _Source:
    """Where an example's arrays live: a shard path, and its open file while it is iterated."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.file: h5py.File | None = None

    def read(self, table: str, column: str, rows) -> np.ndarray:
        """Rows of one column, from the open file or by opening the shard for this read."""
        if self.file is not None and self.file.id.valid:
            return self.file[table][column][rows]
        with h5py.File(self.path, "r") as f:
            return f[table][column][rows]


@dataclass(frozen=True)
class Example:
    """One labelled assembler answer; `*_image`/`render`/`occupancy_*` read from the shard."""

    manual_index: int
    manual_seed: int
    split: str
    step: int
    example: int
    copy: int
    noise: dict
    part_ids: tuple[str, ...]
    part_kinds: tuple[str, ...]
    colors: tuple[int, ...]
    predicted: tuple[Pose, ...]
    correct: tuple[Pose, ...]
    statuses: tuple[str, ...]
    truth_index: tuple[int, ...]
    all_correct: bool
    shard: str
    row: int  # example row in its shard
    _source: _Source = field(repr=False, compare=False)
    _step_row: int = field(repr=False, compare=False)
    _part_rows: tuple[int, int] = field(repr=False, compare=False)

    def manual_image(self) -> np.ndarray:
        """The clean manual image of the step, (H, W, 3) uint8."""
        return self._source.read("steps", "image", self._step_row)

    def render(self) -> np.ndarray:
        """The erroneous assembly after the step (history plus predicted parts), (H, W, 3)."""
        return self._source.read("examples", "render", self.row)

    def part_images(self) -> np.ndarray:
        """Each predicted part alone at its predicted pose, (P, crop, crop, 3) uint8."""
        return self._source.read("example_parts", "image", slice(*self._part_rows))

    def occupancy_before(self) -> np.ndarray:
        """The ground-truth shape before the step, (130, 130, 130) bool."""
        return unpack_occupancy(self._source.read("steps", "occupancy_before", self._step_row))

    def occupancy_after(self) -> np.ndarray:
        """The erroneous shape after the step, (130, 130, 130) bool."""
        return unpack_occupancy(self._source.read("examples", "occupancy_after", self.row))


@dataclass(frozen=True)
class ManualEntry:
    """A manual as stored: its index in the dataset, seed, split, and the manual itself."""

    index: int
    seed: int
    split: str
    manual: Manual


def _strings(ds) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in ds[:]]


def _check_split(split: str | None) -> None:
    if split is not None and split not in SPLITS:
        raise UserError(f"split {split!r} is not one of {', '.join(SPLITS)}")


def shard_examples(path: Path, split: str | None = None) -> Iterator[Example]:
    """The examples of one shard file, in stored order (the file stays open while iterated)."""
    source = _Source(Path(path))
    with h5py.File(path, "r") as f:
        if int(f.attrs.get("schema_version", -1)) not in READABLE_VERSIONS:
            raise UserError(
                f"{path}: schema version {f.attrs.get('schema_version')} is not one of "
                f"{', '.join(map(str, READABLE_VERSIONS))}"
            )
        if "step" not in f["examples"]:
            return
        source.file = f
        m, e, p = f["manuals"], f["examples"], f["example_parts"]
        m_index, m_seed, m_split = m["index"][:], m["seed"][:], _strings(m["split"])
        cols = {
            k: e[k][:]
            for k in (
                "manual_row",
                "step_row",
                "step",
                "example",
                "copy",
                "noise_sigma",
                "noise_mean",
                "all_correct",
                "part_start",
                "n_parts",
            )
        }
        models = _strings(e["noise_model"])
        pid, kind = _strings(p["part_id"]), _strings(p["kind"])
        color, status, truth = p["color"][:], p["status"][:], p["truth_index"][:]
        pred, corr = p["predicted"][:], p["correct"][:]
        name = Path(path).name
        for row in range(len(models)):
            mr = int(cols["manual_row"][row])
            if split is not None and m_split[mr] != split:
                continue
            a = int(cols["part_start"][row])
            b = a + int(cols["n_parts"][row])
            yield Example(
                manual_index=int(m_index[mr]),
                manual_seed=int(m_seed[mr]),
                split=m_split[mr],
                step=int(cols["step"][row]),
                example=int(cols["example"][row]),
                copy=int(cols["copy"][row]),
                noise={
                    "model": models[row],
                    "sigma": float(cols["noise_sigma"][row]),
                    "mean": float(cols["noise_mean"][row]),
                },
                part_ids=tuple(pid[a:b]),
                part_kinds=tuple(kind[a:b]),
                colors=tuple(int(c) for c in color[a:b]),
                predicted=tuple(pose_from_row(r) for r in pred[a:b]),
                correct=tuple(pose_from_row(r) for r in corr[a:b]),
                statuses=tuple(STATUSES[int(s)] for s in status[a:b]),
                truth_index=tuple(int(t) for t in truth[a:b]),
                all_correct=bool(cols["all_correct"][row]),
                shard=name,
                row=row,
                _source=source,
                _step_row=int(cols["step_row"][row]),
                _part_rows=(a, b),
            )
        source.file = None


def shard_manual_entries(path: Path, split: str | None = None) -> Iterator[ManualEntry]:
    """The manuals of one shard file with their index, seed and split, in stored order."""
    with h5py.File(path, "r") as f:
        m = f["manuals"]
        splits, texts = _strings(m["split"]), _strings(m["json"])
        for i, (index, seed) in enumerate(zip(m["index"][:], m["seed"][:], strict=True)):
            if split is None or splits[i] == split:
                yield ManualEntry(int(index), int(seed), splits[i], Manual.from_json(texts[i]))


class DatasetReader:
    """A generated dataset folder: its manifest, its manuals, and its examples, streamed."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.manifest: Manifest = read_manifest(self.folder)

    @property
    def shard_paths(self) -> list[Path]:
        return [self.folder / s.file for s in sorted(self.manifest.shards, key=lambda s: s.index)]

    def manual_entries(self, split: str | None = None) -> Iterator[ManualEntry]:
        """Every stored manual with its index, seed and split (optionally one split only)."""
        _check_split(split)
        for path in self.shard_paths:
            yield from shard_manual_entries(path, split)

    def manuals(self, split: str | None = None) -> Iterator[Manual]:
        """The stored manuals (optionally of one split), rebuilt from their JSON."""
        for entry in self.manual_entries(split):
            yield entry.manual

    def examples(self, split: str | None = None) -> Iterator[Example]:
        """Every example (optionally of one split), shard by shard."""
        _check_split(split)
        for path in self.shard_paths:
            yield from shard_examples(path, split)

    def __len__(self) -> int:
        return self.manifest.examples


def open_dataset(folder: Path | str) -> DatasetReader:
    """A reader for a dataset folder written by `legoeca generate`."""
    return DatasetReader(Path(folder))

"""The shard schema: version, table and column names, and the records a writer takes.

A shard is one HDF5 file of whole manuals laid out as flat, row-aligned tables
(docs/reference/shards.md): `manuals`, `steps`, `step_parts`, `examples`, `example_parts`. Rows of a
child table point at their parent row; parents hold `*_start`/`n_*` ranges into their children.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import atomic
from ..assembly import GRID_SHAPE, STATUSES, Placement, Pose
from ..seeds import SPLITS as SPLITS

# 2: part images drawn at their own size (1: cut from a full frame); docs/reference/shards.md, "Part
# crops"
SCHEMA_VERSION = 2
# versions a reader can read: their tables are the same, only how part images were drawn differs
READABLE_VERSIONS = (1, 2)
SHARD_PATTERN = "shard-{:05d}.h5"
MANIFEST = "manifest.json"
TEMP_SUFFIX = atomic.TEMP_SUFFIX  # a partial shard is shard-XXXXX.h5.tmp: a rerun removes it
PACKED_OCCUPANCY = int(np.prod(GRID_SHAPE)) // 8  # bytes of one np.packbits'd 130³ grid
# HDF5 deflate level for images and voxels (measured: docs/notes/2026-12-shards-encoding.md)
GZIP_LEVEL = 4


def pack_occupancy(grid: np.ndarray) -> np.ndarray:
    """A 130³ boolean grid as packed bits (C order), the form shards store."""
    if grid.shape != GRID_SHAPE:
        raise ValueError(f"occupancy must be {GRID_SHAPE}, got {grid.shape}")
    return np.packbits(grid.reshape(-1))


def unpack_occupancy(packed: np.ndarray) -> np.ndarray:
    """Packed bits back to the 130³ boolean grid."""
    return np.unpackbits(np.asarray(packed, np.uint8)).reshape(GRID_SHAPE).astype(bool)


def status_code(status: str) -> int:
    """A status name as the int8 shards store (index into `STATUSES`)."""
    return STATUSES.index(status)


def pose_row(pose: Pose) -> list[float]:
    """A pose as the (x, y, z, yaw) float32 row shards store."""
    return [pose.x, float(pose.y), pose.z, float(pose.yaw)]


def pose_from_row(row) -> Pose:
    """A stored (x, y, z, yaw) row back to a Pose."""
    return Pose(float(row[0]), int(round(float(row[1]))), float(row[2]), int(round(float(row[3]))))


@dataclass
class PartRecord:
    """One predicted part of an example: type, colour, poses, status and its crop image."""

    part_id: str
    kind: str
    color: int
    predicted: Pose
    correct: Pose
    status: str
    truth_index: int
    image: np.ndarray  # (crop, crop, 3) uint8: the part alone at its predicted pose


@dataclass
class ExampleRecord:
    """One assembler answer for a step (after de-duplication), labelled and rendered."""

    copy: int  # which noisy copy of the step image produced it
    noise: dict  # model, sigma, mean
    parts: list[PartRecord]
    render: np.ndarray  # (H, W, 3) uint8: the erroneous assembly after the step
    occupancy_after: np.ndarray  # packed bits of the erroneous shape after the step

    @property
    def all_correct(self) -> bool:
        return all(p.status == "correct" for p in self.parts)


@dataclass
class StepRecord:
    """One manual step: its clean image, ground-truth parts, the shape before, its examples."""

    step: int
    image: np.ndarray  # (H, W, 3) uint8 clean manual image (the model after the step)
    parts: list[Placement]
    kinds: list[str]
    occupancy_before: np.ndarray  # packed bits
    examples: list[ExampleRecord]


@dataclass
class ManualRecord:
    """Everything one manual contributes to a shard."""

    index: int
    seed: int
    split: str
    manual_json: str
    steps: list[StepRecord]

    @property
    def n_examples(self) -> int:
        return sum(len(s.examples) for s in self.steps)

"""A torch `Dataset` over generated shards (with `legoeca.nets`, the only legoeca code that
imports torch).

HDF5 handles are opened lazily, per process: a DataLoader worker never inherits an open file
from its parent (h5py handles must not cross a fork), and each worker keeps its own.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from .handles import ProcessHandles
from .reader import open_dataset
from .schema import SPLITS, unpack_occupancy

__all__ = ["POSE_COLUMNS", "LegoEcaDataset", "collate_examples"]

#: the columns of a pose row (`predicted`, `correct`)
POSE_COLUMNS = ("x", "y", "z", "yaw")


class LegoEcaDataset(Dataset):
    """Examples of a dataset folder (optionally one split) as dicts of tensors.

    Each item: `manual_image`, `render` (3, H, W) uint8; `part_images` (P, 3, c, c) uint8;
    `occupancy_before`, `occupancy_after` (130, 130, 130) bool (unless `voxels=False`);
    `predicted`, `correct` (P, 4) float32 as (x, y, z, yaw); `status` (P,) int64 indices into
    `legoeca.assembly.STATUSES`; `part_ids` (list of P str); `manual_index`, `step`, `example`.
    """

    def __init__(self, folder: Path | str, split: str | None = None, voxels: bool = True) -> None:
        if split is not None and split not in SPLITS:
            raise ValueError(f"split {split!r} is not one of {SPLITS}")
        self.paths = [str(p) for p in open_dataset(folder).shard_paths]
        self.voxels = voxels
        rows = []
        for i, path in enumerate(self.paths):
            with h5py.File(path, "r") as f:
                manual_row = f["examples"]["manual_row"][:]
                splits = np.array(
                    [s.decode() if isinstance(s, bytes) else s for s in f["manuals"]["split"][:]]
                )
                keep = (
                    np.arange(len(manual_row))
                    if split is None
                    else np.flatnonzero(splits[manual_row] == split)
                )
                rows.append(np.stack([np.full(len(keep), i), keep], axis=1))
        self.index = np.concatenate(rows) if rows else np.zeros((0, 2), np.int64)
        self._files = ProcessHandles(self.paths)

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> dict:
        shard, row = (int(v) for v in self.index[k])
        f = self._files[shard]
        ex, parts, steps = f["examples"], f["example_parts"], f["steps"]
        a = int(ex["part_start"][row])
        b = a + int(ex["n_parts"][row])
        step_row = int(ex["step_row"][row])
        item = {
            "manual_image": _chw(steps["image"][step_row]),
            "render": _chw(ex["render"][row]),
            "part_images": torch.from_numpy(parts["image"][a:b]).permute(0, 3, 1, 2),
            "predicted": torch.from_numpy(parts["predicted"][a:b].astype(np.float32)),
            "correct": torch.from_numpy(parts["correct"][a:b].astype(np.float32)),
            "status": torch.from_numpy(parts["status"][a:b].astype(np.int64)),
            "part_ids": [s.decode() if isinstance(s, bytes) else s for s in parts["part_id"][a:b]],
            "manual_index": int(f["manuals"]["index"][int(ex["manual_row"][row])]),
            "step": int(ex["step"][row]),
            "example": int(ex["example"][row]),
        }
        if self.voxels:
            item["occupancy_before"] = torch.from_numpy(
                unpack_occupancy(steps["occupancy_before"][step_row])
            )
            item["occupancy_after"] = torch.from_numpy(unpack_occupancy(ex["occupancy_after"][row]))
        return item


def _chw(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)


def collate_examples(batch: list[dict]) -> dict:
    """Stack a batch; per-part fields are padded to the largest part count, with `part_mask`
    (B, P) True on real parts (padding must be masked downstream)."""
    n = max(len(b["status"]) for b in batch)
    out: dict = {}
    for key in ("manual_image", "render", "occupancy_before", "occupancy_after"):
        if key in batch[0]:
            out[key] = torch.stack([b[key] for b in batch])
    for key, fill in (("part_images", 0), ("predicted", 0.0), ("correct", 0.0), ("status", -1)):
        padded = []
        for b in batch:
            t = b[key]
            pad = torch.full((n - len(t), *t.shape[1:]), fill, dtype=t.dtype)
            padded.append(torch.cat([t, pad]))
        out[key] = torch.stack(padded)
    out["part_mask"] = torch.stack([torch.arange(n) < len(b["status"]) for b in batch])
    for key in ("part_ids", "manual_index", "step", "example"):
        out[key] = [b[key] for b in batch]
    return out

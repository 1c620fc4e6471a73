"""Examples as SCANet's tensors: from shards (training) or from a StepView (benchmark), and
batches padded to the largest part count with a `part_mask` (docs/SCANET.md).

One prepared example holds `manual_image`, `render` (3, S, S) uint8; `shape_before`,
`shape_after` (D, D, D) bool (the 130³ grids max-pooled); `pixel_index` (D³,) int64 (where each
cell centre projects, -1 outside); per part `part_type`, `part_yaw` (P,) int64, `pose6` (P, 6),
`crops` (P, 3, c, c) uint8, `predicted` (P, 4) (x, y, z, yaw), `predicted_bins` (P, 3) int64
(its position bins), `part_uv` (P, 2) float32 (its reference point: where the centre of the
part at that pose falls in the image, in [-1, 1] inside the view); and, when labelled, the
`correct` poses (P, 4) and the `status`, `rotation` (P,) and `position` (P, 3) targets.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from benchmark.errors import BenchError
from legoeca.assembly import GRID_ORIGIN, VOXEL_LDU, Pose, part_grid
from legoeca.camera import Camera
from legoeca.parts import Catalog, Part

from .config import PART_GRID, ScanetConfig
from .lattice import fold_yaw, pose6, pose_bins

PER_PART = (
    "part_type",
    "part_yaw",
    "pose6",
    "crops",
    "predicted",
    "predicted_bins",
    "part_uv",
    "correct",
    "status",
    "rotation",
    "position",
)
PAD = {"status": -1, "rotation": -1, "position": -1}


class PartTable:
    """Part types as indices (catalog order) and their pooled voxel grids at the 4 yaws."""

    def __init__(self, catalog: Catalog, pool: int) -> None:
        self.catalog = catalog
        self.ids = catalog.ids
        self.index = {pid: i for i, pid in enumerate(self.ids)}
        side = PART_GRID // pool
        grids = np.zeros((len(self.ids) * 4, side, side, side), bool)
        for i, pid in enumerate(self.ids):
            for yaw in range(4):
                grids[4 * i + yaw] = pooled_part_grid(catalog[pid], yaw, pool)
        self.grids = grids

    def type_of(self, part_id: str) -> int:
        return self.index[self.catalog[part_id].id]


def pooled_part_grid(part, yaw: int, pool: int) -> np.ndarray:
    """A part's own voxel grid (`legoeca.assembly.part_grid`, 65³) cut to 64³ and max-pooled
    by `pool` (the cut drops only the far x/z/y face, which no non-base part reaches)."""
    return pool_grid(part_grid(part, yaw)[:PART_GRID, :PART_GRID, :PART_GRID], pool)


def pool_grid(grid: np.ndarray, f: int) -> np.ndarray:
    """A cubic boolean grid max-pooled by `f` per axis."""
    n = grid.shape[0] // f
    return grid.reshape(n, f, n, f, n, f).any(axis=(1, 3, 5))


def pixel_index(camera: Camera, config: ScanetConfig) -> np.ndarray:
    """Where each pooled cell's centre falls in the projection map (row-major), -1 outside."""
    f, d = config.voxel_pool, config.voxel_side
    side = config.image_size // config.project_stride
    c = (np.arange(d) * f + f / 2.0)[:, None]
    axes = [(c - GRID_ORIGIN[a]) * VOXEL_LDU[a] for a in range(3)]
    pts = np.stack(np.meshgrid(*[a[:, 0] for a in axes], indexing="ij"), -1).reshape(-1, 3)
    px, _ = camera.project(pts)
    col = np.floor(px[:, 0] * side / camera.width).astype(np.int64)
    row = np.floor(px[:, 1] * side / camera.height).astype(np.int64)
    inside = (col >= 0) & (col < side) & (row >= 0) & (row < side)
    return np.where(inside, row * side + col, -1)


def part_centre_ldu(part: Part, pose: Pose) -> np.ndarray:
    """The centre of a part's body (the box around its voxels) at a pose, in world LDU."""
    cells = part.voxels_at(pose.yaw)
    hx, y, hz = pose.half
    mid = (cells.min(0) + cells.max(0) + 1) / 2.0 + (hx, 2 * y, hz)
    return mid * VOXEL_LDU


def part_uv(camera: Camera, parts: Sequence[Part], poses: Sequence[Pose]) -> np.ndarray:
    """Each part's reference point (P, 2): its centre at its pose projected by `camera`, as
    (u, v) in [-1, 1] inside the view (x right, y down; `grid_sample(align_corners=False)`)."""
    if not parts:
        return np.zeros((0, 2), np.float32)
    centres = np.stack([part_centre_ldu(p, q) for p, q in zip(parts, poses, strict=True)])
    px, _ = camera.project(centres)
    size = np.array([camera.width, camera.height], float)
    return (px / size * 2.0 - 1.0).astype(np.float32)


def resize(images: torch.Tensor, side: int) -> torch.Tensor:
    """(N, 3, H, W) uint8 -> (N, 3, side, side) uint8 (antialiased bilinear)."""
    if images.shape[-1] == side and images.shape[-2] == side:
        return images.contiguous()
    if len(images) == 0:
        return torch.zeros((0, 3, side, side), dtype=torch.uint8)
    out = F.interpolate(images.float(), size=(side, side), mode="bilinear", antialias=True)
    return out.round().clamp(0, 255).to(torch.uint8)


def _chw(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)


def prepare(
    config: ScanetConfig,
    table: PartTable,
    *,
    manual_image: torch.Tensor,
    render: torch.Tensor,
    crops: torch.Tensor,
    occupancy_before: np.ndarray,
    occupancy_after: np.ndarray,
    pixels: torch.Tensor,
    camera: Camera,
    part_ids: Sequence[str],
    predicted: Sequence[Pose],
    correct: Sequence[Pose] | None = None,
    statuses: Sequence[int] | None = None,
) -> dict:
    """One example as SCANet's tensors (images (3, H, W) / crops (P, 3, h, w) uint8; `camera`
    is the manual's, which drew the images)."""
    s = config.image_size
    parts = [table.catalog[p] for p in part_ids]
    item = {
        "manual_image": resize(manual_image[None], s)[0],
        "render": resize(render[None], s)[0],
        "shape_before": torch.from_numpy(
            pool_grid(np.asarray(occupancy_before), config.voxel_pool)
        ),
        "shape_after": torch.from_numpy(pool_grid(np.asarray(occupancy_after), config.voxel_pool)),
        "pixel_index": pixels,
        "part_type": torch.tensor([table.type_of(p) for p in part_ids], dtype=torch.int64),
        "part_yaw": torch.tensor([p.yaw for p in predicted], dtype=torch.int64),
        "pose6": torch.tensor([pose6(p) for p in predicted], dtype=torch.float32).reshape(-1, 6),
        "crops": resize(crops, config.crop_size),
        "predicted": _rows(predicted),
        "predicted_bins": _bins(predicted),
        "part_uv": torch.from_numpy(part_uv(camera, parts, predicted)),
    }
    if correct is not None and statuses is not None:
        item["correct"] = _rows(correct)
        item["status"] = torch.tensor(list(statuses), dtype=torch.int64)
        item["rotation"] = torch.tensor(
            [fold_yaw(part, c.yaw) for part, c in zip(parts, correct, strict=True)],
            dtype=torch.int64,
        )
        item["position"] = _bins(correct)
    return item


def _bins(poses: Sequence[Pose]) -> torch.Tensor:
    return torch.tensor([pose_bins(p) for p in poses], dtype=torch.int64).reshape(-1, 3)


def _rows(poses: Sequence[Pose]) -> torch.Tensor:
    return torch.tensor([p.to_list() for p in poses], dtype=torch.float32).reshape(-1, 4)


def collate(items: list[dict]) -> dict:
    """Stack examples; per-part fields are padded to the largest count and `part_mask` (B, P)
    is True on real parts (padding never reaches a loss or a real part's output)."""
    n = max(len(it["part_type"]) for it in items)
    out: dict = {}
    for key in ("manual_image", "render", "shape_before", "shape_after", "pixel_index"):
        out[key] = torch.stack([it[key] for it in items])
    for key in PER_PART:
        if key not in items[0]:
            continue
        rows = []
        for it in items:
            t = it[key]
            pad = torch.full((n - len(t), *t.shape[1:]), PAD.get(key, 0), dtype=t.dtype)
            rows.append(torch.cat([t, pad]))
        out[key] = torch.stack(rows)
    out["part_mask"] = torch.stack([torch.arange(n) < len(it["part_type"]) for it in items])
    return out


class ScanetDataset(Dataset):
    """One split of a generated dataset as prepared SCANet examples (optionally kept in memory
    after the first read: an epoch then costs no HDF5 decoding)."""

    def __init__(
        self, folder, split: str, config: ScanetConfig, table: PartTable, cache: bool = True
    ) -> None:
        from legoeca.shards import open_dataset
        from legoeca.shards.torch_dataset import LegoEcaDataset

        self.config, self.table = config, table
        self.examples = LegoEcaDataset(folder, split=split)
        self.cameras = {
            e.index: e.manual.camera for e in open_dataset(folder).manual_entries(split)
        }
        self._pixels: dict[int, torch.Tensor] = {}
        self._cache: dict[int, dict] | None = {} if cache else None

    def __len__(self) -> int:
        return len(self.examples)

    def pixels(self, manual_index: int) -> torch.Tensor:
        if manual_index not in self._pixels:
            cam = self.cameras[manual_index]
            self._pixels[manual_index] = torch.from_numpy(pixel_index(cam, self.config))
        return self._pixels[manual_index]

    def __getitem__(self, k: int) -> dict:
        if self._cache is not None and k in self._cache:
            return self._cache[k]
        raw = self.examples[k]
        pred = [Pose.from_list(r) for r in _snap(raw["predicted"])]
        corr = [Pose.from_list(r) for r in _snap(raw["correct"])]
        item = prepare(
            self.config,
            self.table,
            manual_image=raw["manual_image"],
            render=raw["render"],
            crops=raw["part_images"],
            occupancy_before=raw["occupancy_before"].numpy(),
            occupancy_after=raw["occupancy_after"].numpy(),
            pixels=self.pixels(raw["manual_index"]),
            camera=self.cameras[raw["manual_index"]],
            part_ids=raw["part_ids"],
            predicted=pred,
            correct=corr,
            statuses=raw["status"].tolist(),
        )
        if self._cache is not None:
            self._cache[k] = item
        return item


def _snap(rows: torch.Tensor) -> list[list]:
    """Stored (x, y, z, yaw) float rows as lattice values (x/z half studs, y/yaw ints)."""
    out = []
    for x, y, z, yaw in rows.tolist():
        out.append([round(2 * x) / 2, int(round(y)), round(2 * z) / 2, int(round(yaw))])
    return out


def check_split(folder, split: str) -> None:
    """A dataset split must hold examples (training needs train and val)."""
    from legoeca.shards import open_dataset

    n = sum(1 for _ in open_dataset(folder).manual_entries(split))
    if n == 0:
        raise BenchError(f"--data {folder}: no {split} split (no manual of the dataset is in it)")

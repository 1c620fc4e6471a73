"""Examples as SCANet's tensors: from shards (training) or from a StepView (benchmark), and
batches padded to the largest part count with a `part_mask` (docs/models/scanet.md).

One prepared example holds `manual_image`, `render` (3, S, S) uint8; `shape_before`,
`shape_after` (D, D, D) bool (the 130³ grids max-pooled); `pixel_index` (D³,) int64 (where each
cell centre projects, -1 outside); per part `part_type`, `part_yaw` (P,) int64, `pose6` (P, 6),
`crops` (P, 3, c, c) uint8, `predicted` (P, 4) (x, y, z, yaw), `predicted_bins` (P, 3) int64
(its position bins), `part_uv` (P, 2) float32 (its reference point: where the centre of the
part at that pose falls in the image, in [-1, 1] inside the view); per part and seat the
`seat_tensors` (its seats on the shape before the step); and, when labelled, the `correct`
poses (P, 4), the `status`, `rotation`, `seat_target` (P,) and `position` (P, 3) targets. The
`seat_target` is the row of the true pose among the part's seats (row 0 for a correct part, the
true yaw at the same position for a rotation-only error, -1 when the true pose is no seat);
the loss may train rotation-only errors on row 0 instead (`loss.seat_targets`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from benchmark.errors import BenchError
from legoeca.assembly import GRID_ORIGIN, STATUSES, VOXEL_LDU, Assembly, Pose, part_grid
from legoeca.camera import Camera
from legoeca.parts import Catalog, Part

from .config import PART_GRID, ScanetConfig
from .lattice import fold_yaw, pose6, pose_bins
from .seats import part_seats, seat_index, with_current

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
    "seat_target",
)
# per part and per seat (P, C, ...): padded in both dimensions
PER_SEAT = ("seats", "seat_mask", "seat_uv", "seat_colours", "seat_same")
PAD = {"status": -1, "rotation": -1, "position": -1, "seat_target": -1}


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
    return centres_ldu(part, np.array([[*pose.half, pose.yaw]]))[0]


def _box(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """The corners (4, 3) of the box around the part's voxels at each yaw, in voxel units."""
    lo = np.stack([part.voxels_at(yaw).min(0) for yaw in range(4)]).astype(float)
    hi = np.stack([part.voxels_at(yaw).max(0) + 1 for yaw in range(4)]).astype(float)
    return lo, hi


def _offsets(rows: np.ndarray) -> np.ndarray:
    """Lattice rows (C, 4) as voxel offsets (C, 3)."""
    return np.column_stack([rows[:, 0], 2 * rows[:, 1], rows[:, 2]])


def centres_ldu(part: Part, rows: np.ndarray) -> np.ndarray:
    """`part_centre_ldu` of many lattice rows (C, 4) (hx, y, hz, yaw) at once, (C, 3)."""
    rows = np.asarray(rows).reshape(-1, 4)
    lo, hi = _box(part)
    return ((lo + hi)[rows[:, 3] % 4] / 2.0 + _offsets(rows)) * VOXEL_LDU


# where a seat's top face is looked at: its centre and four points halfway to its corners
TOP_POINTS = np.array([[0.0, 0.0], [-0.5, -0.5], [-0.5, 0.5], [0.5, -0.5], [0.5, 0.5]])


def top_points_ldu(part: Part, rows: np.ndarray) -> np.ndarray:
    """The `TOP_POINTS` of the top face of the part's body box at lattice rows (C, 4), in
    world LDU, (C, K, 3): the face a manual's raised camera sees best."""
    rows = np.asarray(rows).reshape(-1, 4)
    lo, hi = _box(part)
    mid, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    k = len(TOP_POINTS)
    local = np.repeat(mid[:, None], k, 1)
    local[:, :, 0] += TOP_POINTS[None, :, 0] * half[:, None, 0]
    local[:, :, 2] += TOP_POINTS[None, :, 1] * half[:, None, 2]
    local[:, :, 1] = hi[:, None, 1]
    return (local[rows[:, 3] % 4] + _offsets(rows)[:, None]) * VOXEL_LDU


def image_uv(camera: Camera, points_ldu: np.ndarray) -> np.ndarray:
    """World points (N, 3) projected by `camera` as (u, v) in [-1, 1] inside the view (x right,
    y down; `grid_sample(align_corners=False)`), (N, 2) float32."""
    if len(points_ldu) == 0:
        return np.zeros((0, 2), np.float32)
    px, _ = camera.project(points_ldu)
    size = np.array([camera.width, camera.height], float)
    return (px / size * 2.0 - 1.0).astype(np.float32)


def part_uv(camera: Camera, parts: Sequence[Part], poses: Sequence[Pose]) -> np.ndarray:
    """Each part's reference point (P, 2): its centre at its pose, as `image_uv`."""
    centres = [part_centre_ldu(p, q) for p, q in zip(parts, poses, strict=True)]
    return image_uv(camera, np.array(centres).reshape(-1, 3))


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
    shape: Assembly,
    part_ids: Sequence[str],
    predicted: Sequence[Pose],
    correct: Sequence[Pose] | None = None,
    statuses: Sequence[int] | None = None,
) -> dict:
    """One example as SCANet's tensors (images (3, H, W) / crops (P, 3, h, w) uint8; `camera`
    is the manual's, which drew the images; `shape` is the shape before the step, whose free
    connection points give each part's seats)."""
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
    seats = [
        with_current(part_seats(shape, p, config.max_seats), p, q)
        for p, q in zip(parts, predicted, strict=True)
    ]
    item.update(
        seat_tensors(camera, parts, predicted, seats, (manual_image, render), config.colour_blur)
    )
    if correct is not None and statuses is not None:
        item["correct"] = _rows(correct)
        item["status"] = torch.tensor(list(statuses), dtype=torch.int64)
        item["rotation"] = torch.tensor(
            [fold_yaw(part, c.yaw) for part, c in zip(parts, correct, strict=True)],
            dtype=torch.int64,
        )
        item["position"] = _bins(correct)
        item["seat_target"] = torch.tensor(
            [
                0 if STATUSES[st] == "correct" else seat_index(t, p, c)
                for t, p, c, st in zip(seats, parts, correct, statuses, strict=True)
            ],
            dtype=torch.int64,
        )
    return item


def prepare_stored(
    config: ScanetConfig,
    table: PartTable,
    example,
    camera: Camera,
    shape: Assembly,
    pixels: torch.Tensor,
) -> dict:
    """`prepare` of a stored, labelled example (`legoeca.shards.reader.Example`) whose
    manual has `camera`; `shape` is the true shape before its step."""
    return prepare(
        config,
        table,
        manual_image=_chw(example.manual_image()),
        render=_chw(example.render()),
        crops=torch.from_numpy(example.part_images()).permute(0, 3, 1, 2),
        occupancy_before=example.occupancy_before(),
        occupancy_after=example.occupancy_after(),
        pixels=pixels,
        camera=camera,
        shape=shape,
        part_ids=example.part_ids,
        predicted=example.predicted,
        correct=example.correct,
        statuses=[STATUSES.index(s) for s in example.statuses],
    )


def prepare_from_manual(config: ScanetConfig, table: PartTable, example, manual) -> dict:
    """`prepare_stored` with the true shape and pixel index built from `manual`
    (`legoeca.manual.Manual`) alone, no cache: the reference a cached example must equal and
    what measures preparation's cost (docs/models/scanet.md, "Prepared examples")."""
    return prepare_stored(
        config,
        table,
        example,
        manual.camera,
        manual.shape_before(example.step, table.catalog),
        torch.from_numpy(pixel_index(manual.camera, config)),
    )


def seat_tensors(
    camera: Camera,
    parts: Sequence[Part],
    predicted: Sequence[Pose],
    seats: Sequence[np.ndarray],
    images: Sequence[torch.Tensor],
    blur: int = 1,
) -> dict:
    """Each part's seats padded to the example's largest count C (at least 1): `seats`
    (P, C, 4) int64, `seat_mask` (P, C) bool, `seat_uv` (P, C, 2) (the seated part's centre in
    the image), `seat_colours` (P, C, K, 3 * len(images)) uint8 (each full-size image (3, H, W),
    box-filtered over `blur` pixels, read bilinearly at the seat's `TOP_POINTS`; zero on
    padding) and
    `seat_same` (P, C) int64 (1 where the seat is the assembler's position)."""
    n = max([len(t) for t in seats] + [1])
    k = len(TOP_POINTS)
    rows = np.zeros((len(parts), n, 4), np.int64)
    mask = np.zeros((len(parts), n), bool)
    uv = np.zeros((len(parts), n, 2), np.float32)
    top = np.zeros((len(parts), n, k, 2), np.float32)
    same = np.zeros((len(parts), n), np.int64)
    for i, (part, pose, t) in enumerate(zip(parts, predicted, seats, strict=True)):
        rows[i, : len(t)], mask[i, : len(t)] = t, True
        uv[i, : len(t)] = image_uv(camera, centres_ldu(part, t))
        top[i, : len(t)] = image_uv(camera, top_points_ldu(part, t).reshape(-1, 3)).reshape(
            -1, k, 2
        )
        same[i, : len(t)] = (t[:, :3] == np.array(pose.half)).all(1)
    colours = _read_colours(images, torch.from_numpy(top), blur)
    colours[~torch.from_numpy(mask)] = 0  # padding reads nothing (its scores are masked anyway)
    return {
        "seats": torch.from_numpy(rows),
        "seat_mask": torch.from_numpy(mask),
        "seat_uv": torch.from_numpy(uv),
        "seat_colours": colours,
        "seat_same": torch.from_numpy(same),
    }


def _bins(poses: Sequence[Pose]) -> torch.Tensor:
    return torch.tensor([pose_bins(p) for p in poses], dtype=torch.int64).reshape(-1, 3)


def _rows(poses: Sequence[Pose]) -> torch.Tensor:
    return torch.tensor([p.to_list() for p in poses], dtype=torch.float32).reshape(-1, 4)


def _read_colours(images: Sequence[torch.Tensor], uv: torch.Tensor, blur: int = 1) -> torch.Tensor:
    """Images (3, H, W) uint8, each averaged over a `blur` x `blur` box (so pixel noise
    averages out), read bilinearly at points uv (..., 2) in [-1, 1], side by side:
    (..., 3 * len(images)) uint8 (white outside the image, like the background)."""
    grid = uv.reshape(1, 1, -1, 2)
    out = []
    for image in images:
        x = image[None].float()
        if blur > 1:
            x = F.avg_pool2d(x, blur, 1, blur // 2, count_include_pad=False)
        read = F.grid_sample(x - 255.0, grid, mode="bilinear", align_corners=False) + 255.0
        out.append(read[0, :, 0].T)
    rgb = torch.cat(out, -1).round().clamp(0, 255).to(torch.uint8)
    return rgb.reshape(*uv.shape[:-1], -1)


def collate(items: list[dict]) -> dict:
    """Stack examples; per-part fields are padded to the largest count (and per-seat fields to
    the largest seat count), `part_mask` (B, P) is True on real parts and `seat_mask` on real
    seats (padding never reaches a loss or a real part's output)."""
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
    c = max(it["seats"].shape[1] for it in items)
    for key in PER_SEAT:
        rows = []
        for it in items:
            t = it[key]
            pad = (0, 0) * (t.dim() - 2) + (0, c - t.shape[1], 0, n - t.shape[0])
            rows.append(F.pad(t, pad))
        out[key] = torch.stack(rows)
    out["part_mask"] = torch.stack([torch.arange(n) < len(it["part_type"]) for it in items])
    return out


def check_split(folder, split: str) -> None:
    """A dataset split must hold examples (training needs train and val)."""
    from legoeca.shards import open_dataset

    n = sum(1 for _ in open_dataset(folder).manual_entries(split))
    if n == 0:
        raise BenchError(f"--data {folder}: no {split} split (no manual of the dataset is in it)")

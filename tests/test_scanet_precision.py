"""SCANet under bfloat16 autocast, and the default configs' module tree and numerics pinned
(docs/models/scanet.md "Configs"): a checkpoint trained before a config switch existed stays
loadable and means the same."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from benchmark.scanet.config import GRID, ScanetConfig, config_names, load_config
from benchmark.scanet.data import TOP_POINTS, PartTable, collate, pixel_index, prepare
from benchmark.scanet.loss import scanet_loss
from benchmark.scanet.model import Scanet
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.camera import Camera
from legoeca.parts import default_catalog


@pytest.fixture(scope="module", autouse=True)
def single_thread():
    """One torch thread for the module: the pinned numbers then do not depend on the cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def hand_batch(config: ScanetConfig, table: PartTable, parts=(3, 2), seats=5, seed=0) -> dict:
    """A random batch with every tensor `benchmark.scanet.data.collate` makes, padded as it
    pads (parts to the largest count, seats to the largest seat count, targets -1), labels
    included; `parts` gives each example's part count."""
    g = torch.Generator().manual_seed(seed)
    b, p, c = len(parts), max(parts), seats
    s, d, k = config.image_size, config.voxel_side, len(TOP_POINTS)
    side = config.image_size // config.project_stride

    def ints(lo, hi, *shape, dtype=torch.int64):
        return torch.randint(lo, hi, shape, generator=g).to(dtype)

    def uniform(*shape):
        return torch.rand(shape, generator=g)

    mask = torch.arange(p)[None] < torch.tensor(parts)[:, None]
    n_seats = ints(1, c + 1, b, p) * mask
    seat_mask = torch.arange(c)[None, None] < n_seats[..., None]
    per_part = mask[..., None].long()
    per_seat = seat_mask[..., None].long()
    target = (uniform(b, p) * n_seats).long()
    target[uniform(b, p) < 0.25] = -1  # parts whose true pose is not a seat
    target[~mask] = -1
    status = ints(0, 4, b, p)
    status[~mask] = -1
    seat_rows = torch.cat([ints(0, GRID, b, p, c, 3), ints(0, 4, b, p, c, 1)], -1) * per_seat
    return {
        "manual_image": ints(0, 256, b, 3, s, s, dtype=torch.uint8),
        "render": ints(0, 256, b, 3, s, s, dtype=torch.uint8),
        "shape_before": uniform(b, d, d, d) > 0.9,
        "shape_after": uniform(b, d, d, d) > 0.9,
        "pixel_index": ints(-1, side * side, b, d**3),
        "part_type": ints(0, len(table.ids), b, p) * mask,
        "part_yaw": ints(0, 4, b, p) * mask,
        "pose6": uniform(b, p, 6) * per_part,
        "crops": ints(0, 256, b, p, 3, config.crop_size, config.crop_size, dtype=torch.uint8)
        * per_part[..., None, None].to(torch.uint8),
        "predicted": uniform(b, p, 4) * per_part,
        "predicted_bins": ints(0, GRID, b, p, 3) * per_part,
        "part_uv": (uniform(b, p, 2) * 1.8 - 0.9) * per_part,
        "correct": uniform(b, p, 4) * per_part,
        "status": status,
        "rotation": torch.where(mask, ints(0, 4, b, p), -1),
        "position": torch.where(mask[..., None], ints(0, GRID, b, p, 3), -1),
        "seat_target": target,
        "seats": seat_rows,
        "seat_mask": seat_mask,
        "seat_uv": (uniform(b, p, c, 2) * 1.8 - 0.9) * per_seat,
        "seat_colours": ints(0, 256, b, p, c, k, 6, dtype=torch.uint8)
        * per_seat[..., None].to(torch.uint8),
        "seat_same": (uniform(b, p, c) < 0.2).long() * per_seat[..., 0],
        "part_mask": mask,
    }


def paper_sized(name: str) -> bool:
    return load_config(name).image_size >= 512


def reduced(name: str) -> ScanetConfig:
    """A shipped config at a smaller input for CPU speed: every width and depth as shipped;
    `paper`-sized configs at a 32 px image (the smallest its strides allow), 16 px crops and
    13³ shape voxels, the others at 64 px and 32 px crops (`tiny` as shipped)."""
    config = load_config(name)
    if name == "tiny":
        return config
    if paper_sized(name):
        return dataclasses.replace(config, image_size=32, crop_size=16, voxel_pool=10)
    return dataclasses.replace(config, image_size=64, crop_size=32)


def bf16_step(config: ScanetConfig, parts=(3, 2), train: bool = True, frozen=()) -> dict:
    """One forward and backward pass under CPU bfloat16 autocast (the `frozen` submodules get
    no gradient); the loss terms, the outputs' dtypes and whether every gradient is finite."""
    table = PartTable(default_catalog(), config.part_pool)
    torch.manual_seed(0)
    model = Scanet(config, table).train(train)
    for name in frozen:
        getattr(model, name).requires_grad_(False)
    batch = hand_batch(config, table, parts=parts, seats=4)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        outputs = model(batch)
        terms = scanet_loss(outputs, batch, config)
    terms["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    return {
        "terms": terms,
        "dtypes": {o["status"].dtype for o in outputs},
        "grads_finite": all(g is not None and bool(torch.isfinite(g).all()) for g in grads),
        "n_outputs": len(outputs),
    }


@pytest.mark.parametrize("name", [n for n in config_names() if not paper_sized(n)])
def test_forward_and_backward_under_bf16_autocast(name):
    """At 64 px (docs: `reduced`): the dtype mixing does not depend on the input size."""
    config = reduced(name)
    step = bf16_step(config)
    assert step["n_outputs"] == config.decoder_layers
    assert step["dtypes"] == {torch.bfloat16}  # autocast really ran the heads in bf16
    assert all(bool(torch.isfinite(v)) for v in step["terms"].values())
    assert float(step["terms"]["loss"].detach()) > 0 and step["grads_finite"]


@pytest.mark.slow
def test_paper_under_bf16_autocast():
    """Every width and depth of `paper`, at a 32 px input (`reduced`) with one example of one
    part in eval mode (BatchNorm then needs no batch): CPU bfloat16 convolutions have no fast
    kernel on this project's CPU, and even this takes about 20 s."""
    step = bf16_step(reduced("paper"), parts=(1,), train=False)
    assert step["dtypes"] == {torch.bfloat16}
    assert all(bool(torch.isfinite(v)) for v in step["terms"].values())
    assert step["grads_finite"]


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in config_names() if paper_sized(n) and n != "paper"])
def test_paper_ablations_under_bf16_autocast(name):
    """As `paper`, with the shape encoders and the hourglass frozen: the backward pass then
    skips them (their bf16 backward is `paper`'s), and covers everything an ablation changes."""
    step = bf16_step(
        reduced(name), parts=(1,), train=False, frozen=("shape", "part_codes", "backbone")
    )
    assert step["dtypes"] == {torch.bfloat16}
    assert all(bool(torch.isfinite(v)) for v in step["terms"].values())
    assert step["grads_finite"]


def test_hand_batch_has_the_tensors_collate_makes():
    """`hand_batch` stands in for `collate([prepare(...)])`: the same keys, dtypes and
    per-dimension layout, from one real example on a base plate."""
    config = load_config("tiny")
    table = PartTable(default_catalog(), config.part_pool)
    shape = Assembly.from_placements([Placement("3958", Pose(0, 0, 0, 0), 15)], table.catalog)
    cam = Camera.fit_points(np.array([[-200.0, 0, -200], [200, 200, 200]]), width=64, height=64)
    poses = [Pose(0, 1, 0, 0), Pose(1.5, 1, -1, 1)]
    image = torch.full((3, 64, 64), 200, dtype=torch.uint8)
    real = collate(
        [
            prepare(
                config,
                table,
                manual_image=image,
                render=image,
                crops=torch.zeros(2, 3, 24, 24, dtype=torch.uint8),
                occupancy_before=shape.occupancy(),
                occupancy_after=shape.occupancy(),
                pixels=torch.from_numpy(pixel_index(cam, config)),
                camera=cam,
                shape=shape,
                part_ids=["3001", "3004"],
                predicted=poses,
                correct=poses,
                statuses=[0, 0],
            )
        ]
    )
    made = hand_batch(config, table, parts=(2,), seats=real["seats"].shape[2])
    assert set(made) == set(real)
    for key, value in real.items():
        assert made[key].dtype == value.dtype, key
        assert made[key].shape == value.shape, key

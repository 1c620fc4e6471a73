"""SCANet: model shapes, overfitting, padding masking, checkpoints, policy, training CLI and
`legoeca-bench run scanet` end to end, on a tiny dataset generated once for the module."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from benchmark.cli import main as bench
from benchmark.errors import BenchError
from benchmark.scanet.cache import CachedExamples, prepare_cache
from benchmark.scanet.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    load_checkpoint,
    load_model,
    make_checkpoint,
    save_checkpoint,
)
from benchmark.scanet.config import GRID, ScanetConfig, load_config
from benchmark.scanet.data import (
    TOP_POINTS,
    PartTable,
    _read_colours,
    check_split,
    collate,
    part_centre_ldu,
    part_uv,
    pool_grid,
    prepare,
    seat_tensors,
    top_points_ldu,
)
from benchmark.scanet.lattice import bins_pose, pose_bins
from benchmark.scanet.loss import scanet_loss
from benchmark.scanet.model import (
    Scanet,
    part_colour,
    relative_to_absolute,
    sample_at,
    sine_points,
    sine_positions,
)
from benchmark.scanet.policy import PartHeads, correct_part
from benchmark.scanet.seats import part_seats, seat_index, with_current
from benchmark.scanet.train import TrainOptions, train
from legoeca.assemblers.lifting import connection_candidates
from legoeca.assembly import VOXEL_LDU, Assembly, Placement, Pose
from legoeca.camera import Camera
from legoeca.parts import default_catalog

TINY = {
    "image_size": 32,
    "crop_size": 16,
    "voxel_pool": 10,
    "project_stride": 4,
    "shape_channels": 4,
    "shape_layers": 1,
    "part_pool": 8,
    "part_code_dim": 8,
    "part_encoder": [4],
    "stem": 8,
    "hourglass": [8, 12],
    "stacks": 1,
    "feature_dim": 8,
    "d_model": 16,
    "heads": 2,
    "encoder_layers": 1,
    "decoder_layers": 2,
    "ffn": 32,
    "dropout": 0.0,
    "resnet_widths": [8],
    "resnet_blocks": [1],
    "lr": 0.003,
    "batch_size": 4,
    "epochs": 1,
    "threads": 1,
}


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory, halves_dataset):
    """2 manuals of 2 steps at 64 px, one in train and one in val (master seed 0)."""
    out = tmp_path_factory.mktemp("scanet") / "data"
    return halves_dataset(out, steps=2, image_size=64, manuals=2, seed=0, part_crop=32)


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.json"
    path.write_text(json.dumps(TINY))
    return path


@pytest.fixture(scope="module")
def table():
    return PartTable(default_catalog(), TINY["part_pool"])


@pytest.fixture(scope="module")
def trained(tiny_data, tiny_config, tmp_path_factory):
    """One epoch of the tiny config through the CLI."""
    out = tmp_path_factory.mktemp("run") / "run"
    args = ["train", "scanet", "--data", str(tiny_data), "-o", f"config={tiny_config}"]
    res = CliRunner().invoke(bench, [*args, "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    return out


def base_shape(catalog) -> Assembly:
    """A 6 x 6 base plate at the origin: every part has seats on it."""
    return Assembly.from_placements([Placement("3958", Pose(0, 0, 0, 0), 15)], catalog)


def synthetic(config: ScanetConfig, table: PartTable, n_parts: int, seed: int) -> dict:
    """A random but well-formed example with `n_parts` parts (labels included): the true poses
    are seats on a base plate, the assembler's poses random."""
    rng = np.random.default_rng(seed)
    cam = Camera.fit_points(np.array([[-200.0, 0, -200], [200, 200, 200]]), width=64, height=64)
    from benchmark.scanet.data import pixel_index

    shape = base_shape(table.catalog)
    ids = [table.ids[int(i)] for i in rng.integers(1, len(table.ids), size=n_parts)]
    poses = [
        Pose(int(rng.integers(-5, 5)), int(rng.integers(0, 9)), 0.5, int(rng.integers(4)))
        for _ in ids
    ]
    correct = []
    for pid in ids:
        rows = part_seats(shape, table.catalog[pid], config.max_seats)
        correct.append(Pose.from_half(*(int(v) for v in rows[rng.integers(len(rows))])))
    img = lambda *s: torch.from_numpy(rng.integers(0, 255, s, dtype=np.uint8))  # noqa: E731
    return prepare(
        config,
        table,
        manual_image=img(3, 64, 64),
        render=img(3, 64, 64),
        crops=img(n_parts, 3, 24, 24),
        occupancy_before=rng.random((GRID,) * 3) > 0.97,
        occupancy_after=rng.random((GRID,) * 3) > 0.97,
        pixels=torch.from_numpy(pixel_index(cam, config)),
        camera=cam,
        shape=shape,
        part_ids=ids,
        predicted=poses,
        correct=correct,
        statuses=[int(s) for s in rng.integers(4, size=n_parts)],
    )


def _check_shapes(outputs, config, b, p):
    assert len(outputs) == config.decoder_layers
    for out in outputs:
        assert out["status"].shape == (b, p, 4)
        assert out["rotation"].shape == (b, p, 4)
        for axis in "xyz":
            assert out[axis].shape == (b, p, GRID)
        assert out["seats"].shape[:2] == (b, p)
        assert all(torch.isfinite(v).all() for v in out.values())


@pytest.mark.parametrize("name", ["small", "paper"])
def test_shapes_through_the_whole_model(name):
    config = load_config(name)
    if name == "paper":  # full layer structure; lower input resolution and coarser voxels
        config = dataclasses.replace(config, image_size=64, crop_size=32, voxel_pool=10)
    table = PartTable(default_catalog(), config.part_pool)
    model = Scanet(config, table).eval()
    b = 1 if name == "paper" else 2
    batch = collate([synthetic(config, table, 3 - i, i) for i in range(b)])
    with torch.no_grad():
        outputs = model(batch)
    _check_shapes(outputs, config, b, 3)
    if name == "paper":
        assert config.d_model == 256 and config.hourglass == (256, 384, 384, 512)
        assert len(model.encoder) == 6 and len(model.decoder) == 6


def cached(data, config: ScanetConfig, split: str = "train") -> CachedExamples:
    """The prepared examples of a split (the cache is made beside the data on first use)."""
    return CachedExamples(prepare_cache(data, config, progress=False).folder, split)


@pytest.mark.slow
def test_one_batch_overfits(tiny_data, table):
    torch.manual_seed(0)
    config = ScanetConfig.from_dict(TINY)
    ds = cached(tiny_data, config)
    batch = collate([ds[i] for i in range(min(4, len(ds)))])
    uv = batch["part_uv"][batch["part_mask"]]  # the manual's camera frames the model
    assert uv.dtype == torch.float32 and len(uv) > 0 and bool((uv.abs() < 1).all())
    model = Scanet(config, table).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        loss = scanet_loss(model(batch), batch, config)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0] / 10, losses


@pytest.mark.slow
def test_dataset_seats_come_from_the_true_shape_before(tiny_data, table):
    from legoeca.shards import open_dataset

    config = ScanetConfig.from_dict(TINY)
    ds = cached(tiny_data, config)
    manuals = {e.index: e.manual for e in open_dataset(tiny_data).manual_entries()}
    hits = 0
    for k in range(min(6, len(ds))):
        m, step, _ = ds.source(k)
        item = ds[k]
        shape = manuals[m].shape_before(step, table.catalog)
        pooled = pool_grid(shape.occupancy(), config.voxel_pool)
        assert np.array_equal(pooled, item["shape_before"].numpy())
        ids = table.ids
        for j, target in enumerate(item["seat_target"].tolist()):
            if target < 0:
                continue
            hits += 1
            row = item["seats"][j, target].tolist()
            truth = Pose.from_list(item["correct"][j].tolist())
            assert row[:3] == list(truth.half)
            part = table.catalog[ids[int(item["part_type"][j])]]
            assert part.yaws_equivalent(row[3], truth.yaw)
    assert hits > 0


def test_pose_losses_cover_only_the_parts_whose_pose_is_wrong():
    """Position CE reads position/both parts, rotation CE rotation/both parts, status CE all."""
    b, p = 1, 4
    status = torch.tensor([[0, 1, 2, 3]])
    out = {k: torch.randn(b, p, 130) for k in "xyz"}
    out["rotation"], out["status"] = torch.randn(b, p, 4), torch.randn(b, p, 4)
    out["seats"] = torch.randn(b, p, 6)
    batch = {
        "part_mask": torch.ones(b, p, dtype=torch.bool),
        "status": status,
        "position": torch.randint(0, 130, (b, p, 3)),
        "rotation": torch.randint(0, 4, (b, p)),
        "seat_target": torch.tensor([[0, 3, 0, -1]]),
    }
    config = ScanetConfig.from_dict(TINY)
    base = scanet_loss([out], batch, config)
    moved = dict(batch, position=batch["position"].clone(), rotation=batch["rotation"].clone())
    moved["position"][0, [0, 2]] = (moved["position"][0, [0, 2]] + 7) % 130  # right position
    moved["rotation"][0, [0, 1]] = (moved["rotation"][0, [0, 1]] + 1) % 4  # right yaw
    for key in ("position", "rotation", "status", "seat"):
        torch.testing.assert_close(scanet_loss([out], moved, config)[key], base[key])
    # the seat term reads every part with a seat target (part 3, `both`, has none)
    torch.testing.assert_close(
        base["seat"],
        torch.nn.functional.cross_entropy(out["seats"][0, :3], torch.tensor([0, 3, 0])),
    )
    changed = dict(batch, position=batch["position"].clone())
    changed["position"][0, 1] = (changed["position"][0, 1] + 7) % 130  # a wrong position
    assert not torch.equal(scanet_loss([out], changed, config)["position"], base["position"])
    none_wrong = dict(batch, status=torch.zeros_like(status))
    terms = scanet_loss([out], none_wrong, config)
    assert float(terms["position"]) == 0.0 and float(terms["rotation"]) == 0.0
    assert float(terms["seat"]) > 0.0  # right positions still teach "keep it" (row 0)
    assert torch.isfinite(terms["loss"])


def test_padding_is_masked(table):
    torch.manual_seed(1)
    config = ScanetConfig.from_dict(TINY)
    model = Scanet(config, table).eval()
    a, b = synthetic(config, table, 2, 10), synthetic(config, table, 5, 11)
    with torch.no_grad():
        alone = model(collate([a]))
        padded = model(collate([a, b]))
    assert collate([a, b])["part_mask"][0].tolist() == [True, True, False, False, False]
    for one, two in zip(alone, padded, strict=True):
        for key in one:
            c = one[key].shape[2]  # seats: b has more, so a's are padded too
            torch.testing.assert_close(one[key][0], two[key][0, :2, :c], atol=1e-5, rtol=1e-5)


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path, table):
    torch.manual_seed(2)
    config = ScanetConfig.from_dict(TINY)
    model = Scanet(config, table).eval()
    opt = torch.optim.AdamW(model.parameters())
    meta = {"part_crop": 32, "manifest_sha256": "x"}
    save_checkpoint(tmp_path / "m.pt", make_checkpoint(model, opt, config, 0, 0, [], 1.0, meta))
    loaded, state = load_model(tmp_path / "m.pt", torch.device("cpu"))
    assert state["config"] == config.to_dict()
    batch = collate([synthetic(config, table, 3, 5)])
    with torch.no_grad():
        for x, y in zip(model(batch), loaded(batch), strict=True):
            for key in x:
                assert torch.equal(x[key], y[key])


def test_bad_checkpoints_are_one_line_errors(tmp_path):
    with pytest.raises(BenchError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(BenchError, match="not a readable SCANet checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(BenchError, match="not a SCANet checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    old = {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION - 1}
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(BenchError, match=f"version {CHECKPOINT_VERSION - 1}, expected"):
        load_checkpoint(tmp_path / "old.pt")


def test_part_uv_is_the_projected_centre_of_the_part():
    cat = default_catalog()
    brick = cat["3001"]  # 2 x 4 brick, 3 plates (24 LDU) high, footprint centred on the pose
    assert part_centre_ldu(brick, Pose(1, 2, -0.5, 1)).tolist() == [20.0, 28.0, -10.0]
    # seen from azimuth 90: image right is world +x; 64 x 32 px, so xmag 200 and ymag 100 LDU
    cam = Camera((0.0, 12.0, 0.0), 200.0, elevation=30.0, azimuth=90.0, width=64, height=32)
    poses = [Pose(0, 0, 0, 0), Pose(5, 0, 0, 0), Pose(0, 3, 0, 2), Pose(1, 2, -0.5, 1)]
    uv = part_uv(cam, [brick] * 4, poses)
    assert uv.dtype == np.float32 and uv.shape == (4, 2)
    np.testing.assert_allclose(uv[0], [0, 0], atol=1e-6)  # at the camera target
    np.testing.assert_allclose(uv[1], [100 / 200, 0], atol=1e-6)  # 100 LDU right
    np.testing.assert_allclose(uv[2], [0, -24 * np.cos(np.radians(30)) / 100], atol=1e-6)  # up
    px, _ = cam.project(np.array([[20.0, 28.0, -10.0]]))
    np.testing.assert_allclose(uv[3], [px[0, 0] / 32 - 1, px[0, 1] / 16 - 1], atol=1e-6)
    # parts a fitted camera frames are inside the view
    parts = [cat["3001"], cat["3004"], cat["2357"]]
    poses = [Pose(-4, 0, 2.5, 1), Pose(3.5, 6, -1, 0), Pose(0, 12, 4, 3)]
    verts = [
        p.mesh.vertices @ q.rotation().T + q.translation_ldu()
        for p, q in zip(parts, poses, strict=True)
    ]
    uv = part_uv(Camera.fit_points(np.concatenate(verts)), parts, poses)
    assert np.all(np.abs(uv) < 1)
    assert part_uv(cam, [], []).shape == (0, 2)


def test_seat_top_points_and_part_colour():
    brick = default_catalog()["3001"]
    pts = top_points_ldu(brick, np.array([[2, 2, -1, 1]]))  # Pose(1, 2, -0.5, 1)
    assert pts.shape == (1, len(TOP_POINTS), 3)
    assert pts[0, 0].tolist() == [20.0, 40.0, -10.0]  # the top face: 2 plates up, 3 plates high
    vox = brick.voxels_at(1)
    extent = (vox.max(0) + 1 - vox.min(0)) * VOXEL_LDU
    offsets = np.abs(pts[0, 1:] - pts[0, 0])
    assert np.allclose(offsets[:, [0, 2]], extent[[0, 2]] / 4) and np.all(offsets[:, 1] == 0)
    crops = torch.ones(2, 3, 8, 8)
    crops[0, :, 2:5, 2:5] = torch.tensor([0.8, 0.1, 0.2])[:, None, None]
    torch.testing.assert_close(part_colour(crops), torch.tensor([[0.8, 0.1, 0.2], [0, 0, 0]]))


def test_reference_points_sample_and_encode_the_right_place():
    feats = torch.zeros(1, 2, 4, 8)
    feats[0, 0, 1, 6] = (
        1.0  # row 1, column 6: centre at u = (6.5 / 8) * 2 - 1, v = (1.5 / 4) * 2 - 1
    )
    uv = torch.tensor([[[0.625, -0.25], [-0.625, -0.25]]])
    out = sample_at(feats, uv)
    assert out.shape == (1, 2, 2)
    assert out[0, 0].tolist() == [1.0, 0.0] and out[0, 1].tolist() == [0.0, 0.0]
    # a point at a pixel centre gets that pixel's row of the memory's positional encoding
    torch.testing.assert_close(sine_points(uv[0, :1], 16)[0], sine_positions(4, 8, 16, "cpu")[14])


def test_relative_position_head_gathers_absolute_bins():
    offsets = torch.arange(2 * GRID - 1, dtype=torch.float32) - (GRID - 1)  # logit = its offset
    bins = torch.tensor([[[0, 64, GRID - 1], [7, GRID - 1, 0]]])  # (B 1, P 2, 3 axes)
    rel = offsets.expand(1, 2, 3, -1)
    absolute = relative_to_absolute(rel, bins)
    assert absolute.shape == (1, 2, 3, GRID)
    expect = torch.arange(GRID, dtype=torch.float32) - bins[..., None]
    assert torch.equal(absolute, expect)  # bin b is the slice entry at offset b - b_pred
    peak = torch.zeros(1, 2, 3, 2 * GRID - 1)
    peak[..., GRID - 1] = 1.0  # offset 0: keep the assembler's bin, at the grid edges too
    kept = relative_to_absolute(peak, bins)
    assert torch.equal(kept.argmax(-1), bins) and torch.equal(kept.sum(-1), torch.ones(1, 2, 3))
    step = torch.zeros(1, 2, 3, 2 * GRID - 1)
    step[..., GRID] = 1.0  # offset +1: one bin over, anywhere but past the last bin
    moved = relative_to_absolute(step, bins)
    assert moved[0, 0, 0, 1] == 1 and moved[0, 0, 1, 65] == 1 and moved[0, 0, 2].sum() == 0


def _heads(status, rotation=0, x=65, y=16, z=65):
    """Hand-made head scores: one-hot at the given classes (status may be a distribution)."""
    onehot = lambda n, i: np.eye(n)[i]  # noqa: E731
    st = np.asarray(status, float) if np.ndim(status) else onehot(4, status)
    return PartHeads(st, onehot(4, rotation), onehot(GRID, x), onehot(GRID, y), onehot(GRID, z))


def test_policy_on_hand_made_outputs():
    cat = default_catalog()
    two_fold, free, asym = cat["3004"], cat["3005"], cat["2357"]  # yaw classes 0101, 0000, 0123
    cur = Pose(1.5, 3, -2.0, 1)
    # correct: the assembler's pose stays, whatever the other heads say
    assert correct_part(asym, cur, _heads(0, 3, 70, 20, 60)) == ("correct", cur)
    # position: bins (x 2x+65, y 2y+16, z 2z+65) replace the position, yaw kept
    assert correct_part(asym, cur, _heads(1, 3, 60, 22, 70)) == ("position", Pose(-2.5, 3, 2.5, 1))
    # rotation: only the yaw changes
    assert correct_part(asym, cur, _heads(2, 2)) == ("rotation", Pose(1.5, 3, -2.0, 2))
    # a two-fold part: yaw 3 is yaw 1 (the current one): kept; yaw 2 folds to 0
    assert correct_part(two_fold, cur, _heads(2, 3))[1].yaw == 1
    assert correct_part(two_fold, cur, _heads(2, 2))[1].yaw == 0
    assert correct_part(free, cur, _heads(3, 2, 65, 16, 65)) == ("both", Pose(0, 0, 0, 1))
    # both, odd y bins are not plates: the best even bin wins
    y = np.zeros(GRID)
    y[25], y[24] = 0.9, 0.5
    h = dataclasses.replace(_heads(3, 2, 66, 0, 64), y=y)
    assert correct_part(asym, cur, h) == ("both", Pose(0.5, 4, -0.5, 2))
    # the optional threshold on P(not correct)
    p = [0.6, 0.3, 0.05, 0.05]
    assert correct_part(asym, cur, _heads(p, 0, 60))[0] == "correct"
    assert correct_part(asym, cur, _heads(p, 0, 60), threshold=0.5)[0] == "correct"
    assert correct_part(asym, cur, _heads(p, 0, 60), threshold=0.3) == (
        "position",
        Pose(-2.5, 0, 0.0, 1),
    )


def test_policy_takes_the_best_seat_that_fits_the_status():
    cat = default_catalog()
    asym, two_fold = cat["2357"], cat["3004"]  # yaw classes 0123 and 0101
    cur = Pose(1.5, 3, -2.0, 1)
    here = [*cur.half]
    seats = np.array(
        [
            [*here, 1],  # the assembler's own pose: never chosen
            [0, 0, 0, 1],  # same yaw
            [4, 2, 4, 1],  # same yaw, more likely
            [6, 1, 6, 3],  # another yaw, the most likely seat
            [*here[:2], 8, 2],  # another yaw
        ]
    )
    seat = np.array([0.5, 0.1, 0.2, 0.15, 0.05])
    h = dataclasses.replace(_heads(1, 0, 60, 22, 70), seats=seats, seat=seat)
    # position: the best seat at the assembler's yaw class, not the assembler's position
    assert correct_part(asym, cur, h, policy="seat-position") == ("position", Pose(2, 2, 2, 1))
    # both: another yaw class, seat and rotation probabilities multiplied
    both = dataclasses.replace(h, status=np.eye(4)[3], rotation=np.array([0, 0, 0.1, 0.9]))
    assert correct_part(asym, cur, both, policy="seat-position") == (
        "both",
        Pose(3, 1, 3, 3),
    )  # 0.15 * 0.9
    turned = dataclasses.replace(both, rotation=np.array([0, 0, 0.9, 0.1]))
    assert correct_part(asym, cur, turned, policy="seat-position") == (
        "both",
        Pose(1.5, 3, 4, 2),
    )  # 0.05 * 0.9
    # a two-fold part: yaw 3 is yaw 1, the assembler's, so only the yaw-2 seat fits `both`
    assert correct_part(two_fold, cur, both, policy="seat-position") == ("both", Pose(1.5, 3, 4, 2))
    # no seat fits (or none at all): the per-axis argmax, as without seats
    only_here = dataclasses.replace(h, seats=seats[:1], seat=seat[:1])
    assert correct_part(asym, cur, only_here, policy="seat-position") == (
        "position",
        Pose(-2.5, 3, 2.5, 1),
    )
    empty = dataclasses.replace(h, seats=np.zeros((0, 4), int), seat=np.zeros(0))
    assert correct_part(asym, cur, empty, policy="seat-position") == correct_part(
        asym, cur, _heads(1, 0, 60, 22, 70)
    )
    # rotation never reads the seats
    rot_only = dataclasses.replace(h, status=np.eye(4)[2], rotation=np.eye(4)[0])
    assert correct_part(asym, cur, rot_only, policy="seat-position") == (
        "rotation",
        Pose(1.5, 3, -2.0, 0),
    )
    # seat-check: a move needs more seat probability than keeping the position (row 0: 0.5)
    check = {"policy": "seat-check"}
    assert correct_part(asym, cur, h, **check) == ("correct", cur)
    assert correct_part(asym, cur, both, **check) == ("rotation", Pose(1.5, 3, -2.0, 3))
    sure = dataclasses.replace(h, seat=np.array([0.1, 0.1, 0.6, 0.15, 0.05]))
    assert correct_part(asym, cur, sure, **check) == ("position", Pose(2, 2, 2, 1))
    assert correct_part(asym, cur, empty, **check) == correct_part(
        asym, cur, empty, policy="seat-position"
    )
    # seats: the seat head's argmax decides, whatever the status head says
    seats_only = {"policy": "seats"}
    assert correct_part(asym, cur, h, **seats_only) == ("correct", cur)  # row 0
    assert correct_part(asym, cur, sure, **seats_only) == ("position", Pose(2, 2, 2, 1))
    turn = dataclasses.replace(h, seat=np.array([0.1, 0.1, 0.1, 0.1, 0.6]))
    assert correct_part(asym, cur, turn, **seats_only) == ("both", Pose(1.5, 3, 4, 2))
    spin = dataclasses.replace(
        h, seats=np.array([[*here, 1], [*here, 2]]), seat=np.array([0.4, 0.6])
    )
    assert correct_part(asym, cur, spin, **seats_only) == ("rotation", Pose(1.5, 3, -2.0, 2))
    assert correct_part(two_fold, cur, spin, **seats_only) == ("rotation", Pose(1.5, 3, -2.0, 2))
    assert correct_part(asym, cur, empty, **seats_only) == correct_part(
        asym, cur, empty, policy="seat-position"
    )
    # seats with a threshold: a move needs P(not the assembler's pose) >= threshold, where the
    # assembler's pose counts every seat at its position and an equivalent yaw
    assert correct_part(asym, cur, sure, threshold=0.95, **seats_only) == ("correct", cur)
    assert correct_part(asym, cur, sure, threshold=0.85, **seats_only)[0] == "position"
    near = dataclasses.replace(
        h, seats=np.array([[*here, 1], [*here, 3], [4, 2, 4, 1]]), seat=np.array([0.3, 0.3, 0.4])
    )
    moved = ("position", Pose(2, 2, 2, 1))
    assert correct_part(asym, cur, near, threshold=0.5, **seats_only) == moved  # 0.7
    assert correct_part(two_fold, cur, near, threshold=0.5, **seats_only) == ("correct", cur)
    assert correct_part(two_fold, cur, near, **seats_only) == moved
    with pytest.raises(KeyError, match="best"):  # names are checked where options are read
        correct_part(asym, cur, h, policy="best")


def test_seats_are_the_valid_connection_poses_most_voted_first():
    cat = default_catalog()
    shape = base_shape(cat)
    shape.add(Placement("3001", Pose(0, 1, 0, 0), 4))  # a 2 x 4 brick on the plate
    for pid in ("3001", "3004", "2357", "3024"):
        part = cat[pid]
        poses, votes = connection_candidates(shape, part, part.distinct_yaws)
        valid = [
            i for i, r in enumerate(poses) if shape.check(pid, Pose.from_half(*map(int, r))) is None
        ]
        seats = part_seats(shape, part, limit=10_000)
        assert seats.dtype == np.int64 and len(seats) == len(valid) > 0
        # the same rows as checking every candidate, most votes first, ties in row order
        expect = sorted(valid, key=lambda i: -votes[i])
        assert seats.tolist() == poses[expect].tolist()
        assert set(seats[:, 3].tolist()) <= set(part.distinct_yaws)
        assert part_seats(shape, part, limit=3).tolist() == seats[:3].tolist()
        truth = Pose.from_half(*map(int, seats[2]))
        assert seat_index(seats, part, truth) == 2
        assert seat_index(seats, part, Pose(truth.x, truth.y + 40, truth.z, truth.yaw)) == -1
    # an equivalent yaw finds the seat at its class representative
    two_fold = cat["3004"]
    seats = part_seats(shape, two_fold, 100)
    row = seats[seats[:, 3] == 1][0]
    assert seat_index(seats, two_fold, Pose.from_half(*map(int, row[:3]), 3)) >= 0
    # the assembler's pose leads, yaw folded, and is not repeated among the moves
    k = int(np.flatnonzero((seats == row).all(1))[0])
    rows = with_current(seats, two_fold, Pose.from_half(*map(int, row[:3]), 3))
    assert rows[0].tolist() == row.tolist()
    assert rows[1:].tolist() == np.delete(seats, k, 0).tolist()
    away = with_current(seats, two_fold, Pose(30, 20, 30, 2))
    assert away[0].tolist() == [60, 20, 60, 0] and away[1:].tolist() == seats.tolist()


def test_seat_tensors_pad_and_locate_the_seats():
    cat = default_catalog()
    cam = Camera((0.0, 12.0, 0.0), 200.0, elevation=30.0, azimuth=90.0, width=64, height=32)
    parts = [cat["3001"], cat["3024"]]
    predicted = [Pose(0, 1, 0, 0), Pose(2, 1, 2, 0)]
    seats = [np.array([[0, 1, 0, 0], [4, 1, 0, 1]]), np.zeros((0, 4), np.int64)]
    red, blue = torch.zeros(3, 32, 64, dtype=torch.uint8), torch.zeros(3, 32, 64, dtype=torch.uint8)
    red[0], blue[2] = 200, 100
    t = seat_tensors(cam, parts, predicted, seats, (red, blue))
    assert t["seats"].shape == (2, 2, 4) and t["seat_mask"].tolist() == [[True, True], [False] * 2]
    assert t["seat_same"].tolist() == [[1, 0], [0, 0]]
    # both images read on the seat's top face, side by side (flat colours read as themselves)
    assert t["seat_colours"].shape == (2, 2, len(TOP_POINTS), 6)
    assert t["seat_colours"][0, 0, 0].tolist() == [200, 0, 0, 0, 0, 100]
    assert _read_colours([red], torch.tensor([[0.0, 0.0], [3.0, 0.0]])).tolist() == [
        [200, 0, 0],
        [255, 255, 255],  # outside the image: the white background
    ]
    # the points read are the top face's, projected
    top = cam.project(top_points_ldu(parts[0], seats[0][:1]).reshape(-1, 3))[0]
    ramp = torch.arange(64, dtype=torch.uint8).expand(3, 32, 64).contiguous()
    cols = seat_tensors(cam, parts, predicted, seats, (ramp,))["seat_colours"][0, 0, :, 0]
    np.testing.assert_allclose(cols.numpy(), top[:, 0] - 0.5, atol=0.51)
    np.testing.assert_allclose(
        t["seat_uv"][0].numpy(), part_uv(cam, [parts[0]] * 2, [Pose(0, 1, 0, 0), Pose(2, 1, 0, 1)])
    )
    # with a blur, a point reads the mean of the box around it (pixel noise averages out)
    noise = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (3, 32, 64), np.uint8))
    centre = torch.tensor([[(20.5 / 64) * 2 - 1, (10.5 / 32) * 2 - 1]])  # pixel (20, 10)
    box = noise[:, 6:15, 16:25].float().mean((1, 2))
    read = _read_colours([noise], centre, blur=9)[0].float()
    np.testing.assert_allclose(read.numpy(), box.numpy(), atol=0.51)
    assert (read - box).abs().max() < (_read_colours([noise], centre)[0].float() - box).abs().max()
    # near the border the box holds only the pixels inside the image
    corner = torch.tensor([[(0.5 / 64) * 2 - 1, (0.5 / 32) * 2 - 1]])
    inside = noise[:, :5, :5].float().mean((1, 2))
    np.testing.assert_allclose(
        _read_colours([noise], corner, blur=9)[0].float().numpy(), inside.numpy(), atol=0.51
    )
    # batches pad seats to the largest count in both dimensions, masked
    table = PartTable(cat, 8)
    config = ScanetConfig.from_dict(TINY)
    a, b = synthetic(config, table, 1, 3), synthetic(config, table, 3, 4)
    batch = collate([a, b])
    c = max(a["seats"].shape[1], b["seats"].shape[1])
    assert batch["seats"].shape == (2, 3, c, 4) and batch["seat_uv"].shape == (2, 3, c, 2)
    assert batch["seat_mask"][0, 1:].sum() == 0
    assert batch["seat_mask"][0, 0].sum() == a["seat_mask"][0].sum()
    assert bool((batch["seat_target"][0, 1:] == -1).all())


def test_lattice_bins_round_trip():
    for pose in (Pose(-32.5, -8, 32.0, 3), Pose(0, 0, 0, 0), Pose(3.5, 12, -1.5, 2)):
        assert bins_pose(*pose_bins(pose), pose.yaw) == pose


def _log_rows(run):
    with open(run / "log.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_train_writes_checkpoints_logs_and_resumes_deterministically(
    trained, tiny_data, tiny_config, tmp_path
):
    assert {p.name for p in trained.iterdir()} >= {"last.pt", "best.pt", "log.csv", "curves.png"}
    rows = _log_rows(trained)
    assert len(rows) == 1 and float(rows[0]["val_majority_acc"]) > 0
    state = load_checkpoint(trained / "last.pt")
    assert state["dataset"]["part_crop"] == 32 and state["versions"]["torch"] == torch.__version__
    # resume to 2 epochs == 2 epochs from scratch, bit for bit (CPU)
    config = load_config(str(tiny_config))
    resumed = tmp_path / "resumed"
    resumed.mkdir()
    (resumed / "last.pt").write_bytes((trained / "last.pt").read_bytes())
    train(TrainOptions(tiny_data, config, resumed, epochs=2, resume=True, progress=False))
    fresh = tmp_path / "fresh"
    train(TrainOptions(tiny_data, config, fresh, epochs=2, progress=False))
    a, b = load_checkpoint(resumed / "last.pt"), load_checkpoint(fresh / "last.pt")
    assert a["epoch"] == b["epoch"] == 1
    for key in a["model"]:
        assert torch.equal(a["model"][key], b["model"][key]), key
    assert len(_log_rows(resumed)) == 2


@pytest.mark.slow
def test_train_errors_are_one_line(trained, tiny_data, tiny_config, tmp_path):
    runner = CliRunner()
    base = ["train", "scanet", "--data", str(tiny_data), "--no-progress"]
    res = runner.invoke(
        bench, [*base, "-o", f"config={tiny_config}", "--out", str(tmp_path), "--resume"]
    )
    assert res.exit_code == 2 and "no such checkpoint" in res.output
    other = tmp_path / "other.json"
    other.write_text(json.dumps({**TINY, "d_model": 32}))
    res = runner.invoke(bench, [*base, "-o", f"config={other}", "--out", str(trained), "--resume"])
    assert res.exit_code == 2 and "another config (d_model differ)" in res.output
    res = runner.invoke(bench, [*base, "-o", "config=nope", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "nor a JSON file" in res.output
    with pytest.raises(BenchError, match="no test split"):
        check_split(tiny_data, "test")


@pytest.mark.slow
def test_bench_run_scanet_end_to_end(trained, tmp_path):
    runner = CliRunner()
    assert "scanet" in runner.invoke(bench, ["list"]).output
    args = ["run", "scanet", "--manuals", "1", "--min-steps", "2", "--max-steps", "2"]
    args += ["--image-size", "64", "--points-per-part", "20", "--pictures", "0", "--no-progress"]
    out = tmp_path / "bench"
    res = runner.invoke(
        bench, [*args, "-o", f"checkpoint={trained / 'best.pt'}", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["corrector"] == "scanet"
    assert results["config"]["corrector_options"]["checkpoint"].endswith("best.pt")
    assert (out / "per_part.csv").read_text().count("\n") > 1
    # --threshold 1: no part is ever sure enough to be called wrong, so nothing changes
    sure = tmp_path / "sure"
    ckpt = [
        "-o",
        f"checkpoint={trained / 'best.pt'}",
        "-o",
        "threshold=1",
        "-o",
        "policy=seat-check",
    ]
    ckpt += ["--out", str(sure)]
    res = runner.invoke(bench, [*args, *ckpt])
    assert res.exit_code == 0, res.output
    kept = json.loads((sure / "results.json").read_text())
    assert kept["config"]["corrector_options"] == {
        "checkpoint": str(trained / "best.pt"),
        "threshold": 1.0,
        "policy": "seat-check",
    }
    assert (
        kept["metrics"]["corrected"]["component_acc"]
        == kept["metrics"]["assembler"]["component_acc"]
    )
    res = runner.invoke(bench, [*args, *ckpt[:2], "-o", "threshold=2", "--out", str(sure)])
    assert res.exit_code == 2 and "option 'threshold'" in res.output


@pytest.mark.slow
def test_shipped_weights_load_and_run_end_to_end(tmp_path):
    """No --checkpoint: the shipped weights, with their card's policy and threshold, recorded
    in results.json."""
    import hashlib

    from benchmark.scanet import shipped

    card = shipped.card()
    path = shipped.weights_path()
    assert hashlib.sha256(path.read_bytes()).hexdigest() == card["sha256"]
    model, state = load_model(path, torch.device("cpu"))
    # the card's config as trained: the mended `small` recipe (docs/models/scanet.md
    # "Deviations", "The recipe's mends")
    assert "optimizer" not in state and model.config == ScanetConfig.from_dict(card["config"])
    assert model.config.status_evidence and model.config.select == "policy"
    assert model.config.status_weighting == "share" and model.config.schedule == "cosine"
    assert card["policy"] in ("paper", "seat-position", "seat-check", "seats")
    args = ["run", "scanet", "--manuals", "1", "--min-steps", "2", "--max-steps", "2"]
    args += ["--image-size", "64", "--points-per-part", "20", "--pictures", "0", "--no-progress"]
    out = tmp_path / "shipped"
    res = CliRunner().invoke(bench, [*args, "--out", str(out)])
    assert res.exit_code == 0, res.output
    options = json.loads((out / "results.json").read_text())["config"]["corrector_options"]
    assert options["weights"] == f"shipped:{shipped.DEFAULT}"
    assert options["weights_sha256"] == card["sha256"]
    assert options["policy"] == card["policy"]
    assert options.get("threshold") == card["threshold"]
    # a policy given on the command line wins over the card's
    res = CliRunner().invoke(bench, [*args, "-o", "policy=paper", "--out", str(tmp_path / "p")])
    assert res.exit_code == 0, res.output
    chosen = json.loads((tmp_path / "p" / "results.json").read_text())["config"]
    assert chosen["corrector_options"]["policy"] == "paper"


def test_log_has_the_status_auc_and_the_checkpoint_the_train_status_counts(trained, tiny_data):
    rows = _log_rows(trained)
    assert float(rows[0]["val_best_acc"]) >= float(rows[0]["val_paper_acc"])
    state = load_checkpoint(trained / "last.pt")
    config = ScanetConfig.from_dict(TINY)
    folder = prepare_cache(tiny_data, config, progress=False).folder
    splits = {s: CachedExamples(folder, s) for s in ("train", "val")}
    status = {s: torch.cat([d[k]["status"] for k in range(len(d))]) for s, d in splits.items()}
    counts = torch.bincount(status["train"], minlength=4).tolist()
    assert state["dataset"]["status_counts"] == counts
    auc = float(rows[0]["val_status_auc"])
    if len(set((status["val"] > 0).tolist())) == 2:
        assert 0.0 <= auc <= 1.0
    else:  # a val split of one kind has no AUC
        assert math.isnan(auc)


def test_tune_decides_as_the_benchmark_corrector_on_the_same_inputs(trained, tiny_data):
    """tune's sweep (and the val accuracies) and the corrector share the decision code: on
    every val example, at thresholds on both sides of 0.5, the same (status, pose) per part."""
    from benchmark.correctors.base import CorrectorEnv
    from benchmark.scanet.corrector import ScanetCorrector
    from benchmark.scanet.engine import Loop, val_parts
    from benchmark.scanet.tune import tune

    result = tune(trained / "best.pt", tiny_data, loop=Loop(torch.device("cpu")), progress=False)
    assert {r["threshold"] for r in result["rows"]} >= {None, 0.1, 0.3, 0.5, 0.9}
    model, _ = load_model(trained / "best.pt", torch.device("cpu"))
    folder = prepare_cache(tiny_data, model.config, progress=False).folder
    val = CachedExamples(folder, "val")
    one = dataclasses.replace(model.config, batch_size=1)  # the corrector's batch: one example
    parts, _ = val_parts(model, val, one, Loop(torch.device("cpu")))
    catalog = default_catalog()
    checked = 0
    for policy, threshold in [("paper", None), ("paper", 0.1), ("seat-check", 0.3), ("seats", 0.9)]:
        options = {"checkpoint": str(trained / "best.pt"), "policy": policy}
        if threshold is not None:
            options["threshold"] = threshold
        corrector = ScanetCorrector(CorrectorEnv(object(), catalog, 64, options))
        at = 0
        for k in range(len(val)):
            item = val[k]
            n = len(item["part_type"])
            mine = parts[at : at + n]
            at += n
            decided = corrector.decide(item, [v.part for v in mine], [v.current for v in mine])
            tuned = [correct_part(v.part, v.current, v.heads, threshold, policy) for v in mine]
            assert decided == tuned, (policy, threshold, k)
            checked += n
    assert at == len(parts) and checked > 0


def plant_val_rows(monkeypatch) -> None:
    """Training's val rows, planted: epoch 2 has the lowest loss, epoch 3 the best policy
    accuracy."""
    from benchmark.scanet import train as train_module
    from benchmark.scanet.engine import EVAL_COLUMNS

    planted = iter([(1.0, 0.50), (0.5, 0.40), (2.0, 0.60)])

    def evaluate(*args, **kwargs):
        loss, acc = next(planted)
        return {**dict.fromkeys(EVAL_COLUMNS, 0.5), "val_loss": loss, "val_best_acc": acc}

    monkeypatch.setattr(train_module, "evaluate", evaluate)


@pytest.mark.parametrize("select, best_epoch", [("policy", 2), ("loss", 1)])
def test_best_checkpoint_follows_the_configs_selection(
    select, best_epoch, tiny_data, tiny_config, tmp_path, monkeypatch
):
    """Planted val rows: epoch 2 has the lowest loss, epoch 3 the best policy accuracy."""
    plant_val_rows(monkeypatch)
    config = dataclasses.replace(load_config(str(tiny_config)), select=select)
    train(TrainOptions(tiny_data, config, tmp_path, epochs=3, progress=False))
    assert load_checkpoint(tmp_path / "best.pt")["epoch"] == best_epoch
    assert load_checkpoint(tmp_path / "last.pt")["epoch"] == 2


def test_shipped_card_has_the_whole_runs_curves_and_names_the_best_epoch(
    tiny_data, tiny_config, tmp_path, monkeypatch
):
    """`shipped.ship` of a best.pt from before the run's last epoch: the checkpoint is that
    epoch's, the card's val curves are every epoch's (last.pt's), and its page says both."""
    from benchmark.scanet import shipped

    plant_val_rows(monkeypatch)
    config = dataclasses.replace(load_config(str(tiny_config)), select="loss")
    run = tmp_path / "run"
    train(TrainOptions(tiny_data, config, run, epochs=3, progress=False))
    best = {"policy": "seats", "threshold": 0.7, "val_acc": 0.5}
    (run / "tune.json").write_text(json.dumps({"rows": [best], "best": best, "assembler_acc": 0.4}))
    monkeypatch.setattr(shipped, "WEIGHTS_DIR", tmp_path / "weights")
    out = shipped.ship(run / "best.pt", run / "tune.json", "t", {"training_seconds": 60.0})
    info = json.loads((tmp_path / "weights" / "t.json").read_text())
    assert load_checkpoint(out)["epoch"] == 1 and info["epoch"] == 2
    assert [r["epoch"] for r in info["val_curves"]] == [1, 2, 3]
    page = (tmp_path / "weights" / "t.md").read_text()
    assert "3 epochs in 1 min, the checkpoint of epoch 2" in page
    assert info["policy"] == "seats" and info["threshold"] == 0.7
    # a threshold chosen after tune replaces the sweep's only with its reason
    with pytest.raises(BenchError, match="threshold_chosen"):
        shipped.ship(run / "best.pt", run / "tune.json", "t", {"threshold": 0.9})
    why = {"threshold": 0.9, "threshold_chosen": "0.9, on chained val runs"}
    shipped.ship(run / "best.pt", run / "tune.json", "t", {"training_seconds": 60.0, **why})
    info = json.loads((tmp_path / "weights" / "t.json").read_text())
    assert info["threshold"] == 0.9 and info["tune_threshold"] == 0.7
    page = (tmp_path / "weights" / "t.md").read_text()
    assert "threshold 0.7, chosen with" in page and "- threshold: 0.9, on chained" in page

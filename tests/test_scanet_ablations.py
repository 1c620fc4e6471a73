"""SCANet's config switches (docs/models/scanet.md "Ablations" and "Deviations"): Table 2's
ablations remove what they say, the fidelity switches do what they say, and with every switch at its
default the shipped configs build today's module tree with today's numerics."""

from __future__ import annotations

import dataclasses
import functools
import hashlib

import numpy as np
import pytest
import torch
from test_scanet_precision import hand_batch, reduced, single_thread  # noqa: F401 (autouse)

from benchmark.errors import BenchError
from benchmark.scanet.config import ScanetConfig, config_names, load_config
from benchmark.scanet.data import TOP_POINTS, PartTable, pool_grid
from benchmark.scanet.lattice import pose_bins
from benchmark.scanet.loss import scanet_loss
from benchmark.scanet.model import Scanet, part_cells, posed_grids
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.nets import DetrDecoderLayer, DetrEncoderLayer
from legoeca.parts import default_catalog

SWITCHES = {  # every switch at its default
    "assembly_branch": True,
    "image_encoder": True,
    "pose_encoder": True,
    "query_voxels": "yaw",
    "part_code": "mean",
    "part_types": 5,
    "positions": "input",
    # the recipe's mends (docs/models/scanet.md "Deviations"), and the loss weights `small` changed
    "status_evidence": False,
    "rotation_seat": "assembler",
    "status_weighting": "none",
    "status_correct_share": 0.4,
    "select": "loss",
    "warmup": 0,
    "schedule": "constant",
    "lr_drop": 0,
    "lr_decay": 0.1,
    "clip": 0.0,
    "alpha": 1.0,
    "gamma": 0.5,
}
RECIPE = ("alpha", "gamma")  # keys older than the switches, kept in a saved config
# sha256 of the state_dict's "name:shape" lines, computed with the code before the switches
TREES = {
    "tiny": "6baaa1296e61c90220fa1b9e37b0cfacef0cccd54e1b86ac2e4ba5045fd1dd16",
    "small": "84465110127b21587eff32dba2e3f11c4f0704d21c14c48bf5a56ff7afe4b739",
    "paper": "ed1f1e98f229d03b3a6a6543cb10859887cf12ab810b52abfc0f4b963734afb0",
}
# the loss and, per head, the abs-sum of the last decoder layer's real rows on `hand_batch`
# (seed 0, train mode), computed with the code before the switches
FORWARD = {
    "tiny": (17.49906, [3.612718, 4.409618, 137.440948, 134.742921, 127.643101, 3.20829]),
    "small": (17.695435, [3.249135, 4.533478, 148.13924, 138.872257, 131.377114, 7.246328]),
}
HEADS = ("status", "rotation", "x", "y", "z", "seats")


@functools.cache
def _table(pool: int) -> PartTable:
    return PartTable(default_catalog(), pool)


def table(config: ScanetConfig) -> PartTable:
    return _table(config.part_pool)


def build(config: ScanetConfig, seed: int = 0) -> Scanet:
    torch.manual_seed(seed)
    return Scanet(config, table(config))


def tree(model: torch.nn.Module) -> str:
    text = "\n".join(f"{k}:{tuple(v.shape)}" for k, v in model.state_dict().items())
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("name", sorted(TREES))
def test_default_switches_keep_todays_module_tree(name):
    config = dataclasses.replace(load_config(name), **SWITCHES)
    assert tree(build(config)) == TREES[name]


@pytest.mark.parametrize("name", sorted(FORWARD))
def test_default_switches_keep_todays_numerics(name):
    config = dataclasses.replace(load_config(name), **SWITCHES)
    model = build(config).train()
    batch = hand_batch(config, table(config))
    with torch.no_grad():
        outputs = model(batch)
    loss, sums = FORWARD[name]
    last, m = outputs[-1], batch["part_mask"]
    got = [float(last[k][m].double().abs().sum()) for k in HEADS[:-1]]
    got.append(float(last["seats"][batch["seat_mask"]].double().abs().sum()))
    np.testing.assert_allclose(got, sums, rtol=1e-4)
    # the batch's seat targets as they are, as the loss read them before `rotation_seat`
    as_given = dataclasses.replace(config, rotation_seat="true")
    got_loss = float(scanet_loss(outputs, batch, as_given)["loss"])
    np.testing.assert_allclose(got_loss, loss, rtol=1e-5)


def test_a_config_saved_before_the_switches_loads_as_the_same_config():
    for name in ("tiny", "small"):
        config = dataclasses.replace(load_config(name), **SWITCHES)
        old = {k: v for k, v in config.to_dict().items() if k not in SWITCHES or k in RECIPE}
        assert ScanetConfig.from_dict(old) == config
        assert ScanetConfig.from_dict(old).to_dict() == config.to_dict()


def outputs_of(model: Scanet, batch: dict) -> list[torch.Tensor]:
    with torch.no_grad():
        return [o[k] for o in model(batch) for k in HEADS]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.allclose(x, y, atol=1e-6) for x, y in zip(a, b, strict=True))


def names_of(model: Scanet) -> set[str]:
    return {k.split(".")[0] for k in model.state_dict()}


def test_shipped_configs_include_the_ablations_and_bad_names_list_them():
    names = config_names()
    for base in ("small", "paper"):
        for ablation in ("wo-ar", "wo-im", "wo-6d-im"):
            assert f"{base}-{ablation}" in names
    with pytest.raises(BenchError, match="not one of .*small-wo-ar.*nor a JSON file"):
        load_config("small-wo-everything")
    for key, value in [("query_voxels", "rotated"), ("part_code", "sum"), ("positions", 1)]:
        with pytest.raises(BenchError, match=f"{key} .* is not one of"):
            ScanetConfig.from_dict({key: value})
    with pytest.raises(BenchError, match="image_encoder 'no' must be true or false"):
        ScanetConfig.from_dict({"image_encoder": "no"})


def test_ablations_differ_from_their_base_only_in_their_switches():
    for base in ("small", "paper"):
        full = load_config(base).to_dict()
        for ablation, keys in [
            ("wo-ar", {"assembly_branch"}),
            ("wo-im", {"image_encoder"}),
            ("wo-6d-im", {"image_encoder", "pose_encoder", "query_voxels"}),
        ]:
            cut = load_config(f"{base}-{ablation}").to_dict()
            assert {k for k in full if full[k] != cut[k]} == keys


def test_without_the_assembly_branch_the_render_and_shape_after_are_never_read():
    config = reduced("small-wo-ar")
    model = build(config).eval()
    assert model.difference[0].body[0].in_channels == config.feature_dim  # f alone, not [f, f']
    assert model.reference_features.in_features == config.feature_dim
    assert model.seat_colours[0].in_features == 2 * 3 * len(TOP_POINTS)  # manual, manual - tint
    batch = hand_batch(config, table(config))
    base = outputs_of(model, batch)
    for key in ("render", "shape_after"):
        other = dict(batch, **{key: hand_batch(config, table(config), seed=1)[key]})
        assert same(outputs_of(model, other), base)
    seat_colours = batch["seat_colours"].clone()
    seat_colours[..., 3:] = 255 - seat_colours[..., 3:]  # the render's colours at the seats
    assert same(outputs_of(model, dict(batch, seat_colours=seat_colours)), base)
    full = build(reduced("small")).eval()  # while the full model reads them
    other = dict(batch, render=hand_batch(config, table(config), seed=1)["render"])
    assert not same(outputs_of(full, other), outputs_of(full, batch))


def test_without_the_image_encoder_the_crops_are_never_read():
    config = reduced("small-wo-im")
    model = build(config).eval()
    assert "crop" not in names_of(model) and "pose" in names_of(model)
    assert model.part_voxels.fc.out_features == config.d_model  # the whole query
    assert model.pose[2].out_features == config.d_model
    assert model.seat_colours[0].in_features == 2 * 3 * len(TOP_POINTS)  # manual, render
    batch = hand_batch(config, table(config))
    crops = hand_batch(config, table(config), seed=1)["crops"]
    assert same(outputs_of(model, dict(batch, crops=crops)), outputs_of(model, batch))
    assert "crop" in names_of(build(reduced("small")))


def test_without_the_pose_and_image_encoders_the_query_sees_the_posed_voxels():
    config = reduced("small-wo-6d-im")
    model = build(config).eval()
    assert not {"crop", "pose"} & names_of(model)
    assert model.part_voxels.fc.out_features == config.d_model
    batch = hand_batch(config, table(config))
    base = outputs_of(model, batch)
    pose6 = torch.rand(batch["pose6"].shape)
    assert same(outputs_of(model, dict(batch, pose6=pose6)), base)  # no 6-D pose MLP
    bins = batch["predicted_bins"].clone()
    bins[batch["part_mask"]] = (bins[batch["part_mask"]] + 20) % 100  # the parts moved
    moved = dict(batch, predicted_bins=bins)
    status = lambda m, b: [o["status"] for o in m(b)]  # noqa: E731 (reads no bins itself)
    with torch.no_grad():
        assert not same(status(model, moved), status(model, batch))
        unposed = build(dataclasses.replace(config, query_voxels="yaw")).eval()
        assert same(status(unposed, moved), status(unposed, batch))


def test_posed_grids_are_the_part_placed_in_the_pooled_shape_grid():
    cat = default_catalog()
    parts = PartTable(cat, 8)
    cells, count = part_cells(parts)
    for pid, pose in [("3001", Pose(2, 3, -1.5, 1)), ("2357", Pose(-6, 0, 4, 3))]:
        row = 4 * parts.type_of(pid) + pose.yaw
        shape = Assembly.from_placements([Placement(pid, pose, 4)], cat, check=False)
        occupancy = shape.occupancy()
        bins = torch.tensor([pose_bins(pose)])
        for pool in (5, 10):
            grid = posed_grids(cells[[row]], count[[row]], bins, pool, 130 // pool)
            assert torch.equal(grid[0].bool(), torch.from_numpy(pool_grid(occupancy, pool)))


def test_canonical_query_voxels_ignore_the_assembler_yaw():
    config = dataclasses.replace(reduced("small"), query_voxels="canonical")
    batch = hand_batch(config, table(config))
    yaw = (batch["part_yaw"] + 1) % 4
    for voxels, changes in (("canonical", False), ("yaw", True)):
        model = build(dataclasses.replace(config, query_voxels=voxels)).eval()
        moved = outputs_of(model, dict(batch, part_yaw=yaw))
        assert same(moved, outputs_of(model, batch)) is not changes


def test_concatenated_part_code_is_the_unique_types_in_slots():
    config = dataclasses.replace(load_config("tiny"), part_code="concat", part_types=3)
    model = build(config).eval()
    assert model.backbone.glasses[0].inner.fuse[0].in_channels == 12 + 3 * config.part_code_dim
    mask = torch.tensor([[True, True, True, False], [True, True, False, False]])
    types = torch.tensor([[7, 3, 7, 0], [3, 7, 0, 0]])  # the same two types, one twice
    with torch.no_grad():
        code = model._step_code({"part_mask": mask, "part_type": types})
        alone = model.part_codes(model.part_grids[torch.tensor([4 * 3, 4 * 7])])
    assert code.shape == (2, 3 * config.part_code_dim)
    torch.testing.assert_close(code[0], code[1])
    torch.testing.assert_close(code[0, : 2 * config.part_code_dim], alone.flatten())
    assert float(code[0, 2 * config.part_code_dim :].abs().sum()) == 0.0  # the empty slot


def test_detr_layers_are_the_standard_ones_without_positional_terms():
    torch.manual_seed(0)
    d, heads, ffn = 16, 2, 32
    x, memory = torch.randn(2, 5, d), torch.randn(2, 7, d)
    pad = torch.tensor([[False] * 5, [False, False, False, True, True]])
    ours = DetrEncoderLayer(d, heads, ffn, 0.0).eval()
    torch_layer = torch.nn.TransformerEncoderLayer(d, heads, ffn, 0.0, batch_first=True).eval()
    torch_layer.load_state_dict(rename(ours.state_dict()))
    with torch.no_grad():
        torch.testing.assert_close(ours(x, torch.zeros(5, d)), torch_layer(x))
        assert not torch.allclose(ours(x, torch.randn(5, d)), torch_layer(x))
    ours_dec = DetrDecoderLayer(d, heads, ffn, 0.0).eval()
    torch_dec = torch.nn.TransformerDecoderLayer(d, heads, ffn, 0.0, batch_first=True).eval()
    torch_dec.load_state_dict(rename(ours_dec.state_dict()))
    zero_q, zero_m = torch.zeros(2, 5, d), torch.zeros(7, d)
    with torch.no_grad():
        want = torch_dec(x, memory, tgt_key_padding_mask=pad)
        torch.testing.assert_close(ours_dec(x, memory, zero_q, zero_m, pad), want)
        # the query embedding reaches a zero decoder input through the attention queries
        start = ours_dec(torch.zeros_like(x), memory, x, zero_m, pad)
        assert float(start.std()) > 0.1


def rename(state: dict) -> dict:
    """Our DETR layers' parameter names as torch's transformer layers name them."""
    names = {"ffn.0.": "linear1.", "ffn.3.": "linear2.", "cross_attn.": "multihead_attn."}
    out = {}
    for key, value in state.items():
        for ours, theirs in names.items():
            key = key.replace(ours, theirs)
        out[key] = value
    return out


def test_every_layer_positions_run_and_differ_from_input_positions():
    config = dataclasses.replace(load_config("tiny"), positions="every-layer")
    model = build(config).eval()
    assert all(isinstance(layer, DetrEncoderLayer) for layer in model.encoder)
    batch = hand_batch(config, table(config))
    got = outputs_of(model, batch)
    assert all(bool(torch.isfinite(t).all()) for t in got)
    plain = build(dataclasses.replace(config, positions="input")).eval()
    assert not same(got, outputs_of(plain, batch))

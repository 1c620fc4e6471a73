"""SCANet's recipe mends (docs/models/scanet.md "Deviations"): the status head reads the seat
evidence, rotation-only errors train the seat at the true yaw, the status classes are weighted,
the thresholds reach both sides of 0.5, the learning rate follows its schedule with clipped
gradients, and the status head's AUC is what it says."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from test_scanet_precision import hand_batch, single_thread  # noqa: F401 (autouse)

from benchmark.scanet.config import ScanetConfig, load_config
from benchmark.scanet.data import PartTable, collate, pixel_index, prepare
from benchmark.scanet.engine import THRESHOLDS, auc
from benchmark.scanet.lattice import fold_yaw
from benchmark.scanet.loss import scanet_loss, seat_targets, status_weights
from benchmark.scanet.model import Scanet
from benchmark.scanet.policy import decide_status
from benchmark.scanet.schedule import lr_factor, optimiser_steps
from benchmark.scanet.seats import part_seats
from legoeca.assembly import STATUSES, Assembly, Placement, Pose
from legoeca.camera import Camera
from legoeca.parts import default_catalog


@pytest.fixture(scope="module")
def tiny() -> ScanetConfig:
    return load_config("tiny")


@pytest.fixture(scope="module")
def table(tiny) -> PartTable:
    return PartTable(default_catalog(), tiny.part_pool)


def _status(config: ScanetConfig, table: PartTable, batch: dict) -> torch.Tensor:
    torch.manual_seed(0)
    model = Scanet(config, table).eval()
    with torch.no_grad():
        return model(batch)[-1]["status"][batch["part_mask"]]


def test_status_head_reads_the_evidence_at_the_assembler_pose(tiny, table):
    batch = hand_batch(tiny, table)
    other = dict(batch)
    colours = batch["seat_colours"].clone()
    colours[:, :, 0] = 255 - colours[:, :, 0]  # only the colours at the assembler's own pose
    other["seat_colours"] = colours
    wired = dataclasses.replace(tiny, status_evidence=True)
    a, b = _status(wired, table, batch), _status(wired, table, other)
    assert (a - b).abs().amax(-1).min() > 1e-6  # every real part's status logits move
    # without the switch the status head never sees the evidence
    assert torch.equal(_status(tiny, table, batch), _status(tiny, table, other))


def _rotated_example(config: ScanetConfig, table: PartTable) -> tuple[dict, Pose, Pose]:
    """One 2 x 4 brick on a base plate whose assembler pose is its true position at a quarter
    turn: a rotation-only error."""
    catalog = table.catalog
    shape = Assembly.from_placements([Placement("3958", Pose(0, 0, 0, 0), 15)], catalog)
    part = catalog["3001"]
    rows = part_seats(shape, part, config.max_seats)
    truth = Pose.from_half(*(int(v) for v in rows[rows[:, 3] == 0][3]))
    wrong = Pose(truth.x, truth.y, truth.z, 1)
    assert not part.yaws_equivalent(wrong.yaw, truth.yaw)
    cam = Camera.fit_points(np.array([[-200.0, 0, -200], [200, 200, 200]]), width=64, height=64)
    img = torch.full((3, 64, 64), 200, dtype=torch.uint8)
    item = prepare(
        config,
        table,
        manual_image=img,
        render=img,
        crops=torch.zeros(1, 3, 24, 24, dtype=torch.uint8),
        occupancy_before=np.zeros((130,) * 3, bool),
        occupancy_after=np.zeros((130,) * 3, bool),
        pixels=torch.from_numpy(pixel_index(cam, config)),
        camera=cam,
        shape=shape,
        part_ids=["3001"],
        predicted=[wrong],
        correct=[truth],
        statuses=[STATUSES.index("rotation")],
    )
    return item, truth, wrong


def test_a_rotation_only_error_trains_the_true_yaw_at_the_same_position(tiny, table):
    item, truth, wrong = _rotated_example(tiny, table)
    k = int(item["seat_target"][0])
    assert k > 0  # not row 0, the assembler's own (wrong) yaw
    row = item["seats"][0, k].tolist()
    assert row[:3] == list(truth.half) == list(wrong.half)  # the same position
    assert row[3] == fold_yaw(table.catalog["3001"], truth.yaw)  # the true yaw
    batch = collate([item])
    fixed = dataclasses.replace(tiny, rotation_seat="true")
    assert seat_targets(batch, fixed).tolist() == [[k]]
    assert seat_targets(batch, tiny).tolist() == [[0]]  # the shipped weights' recipe: row 0
    # and the seat term trains that row
    torch.manual_seed(0)
    with torch.no_grad():
        outputs = Scanet(fixed, table)(batch)
    want = np.mean([float(F.cross_entropy(o["seats"][0, :1], torch.tensor([k]))) for o in outputs])
    assert float(scanet_loss(outputs, batch, fixed)["seat"]) == pytest.approx(want, rel=1e-5)


def test_status_weights_set_the_prior_the_loss_trains_for():
    counts = [740, 120, 90, 50]
    share = ScanetConfig(status_weighting="share", status_correct_share=0.4)
    w = np.array(status_weights(share, counts))
    n = np.array(counts, float)
    assert (w * n)[0] / (w * n).sum() == pytest.approx(0.4)
    assert (w * n).sum() == pytest.approx(n.sum())  # a mean weight of 1 per part
    assert w[1] == w[2] == w[3]  # the wrong ones keep their train proportions
    balanced = np.array(status_weights(ScanetConfig(status_weighting="balanced"), counts))
    np.testing.assert_allclose(balanced * n / (balanced * n).sum(), 0.25)
    assert status_weights(ScanetConfig(), counts) is None
    absent = np.array(status_weights(ScanetConfig(status_weighting="balanced"), [10, 0, 5, 5]))
    assert np.isfinite(absent).all()  # a class the train split lacks gets a finite weight
    np.testing.assert_allclose(absent[[0, 2, 3]] * [10, 5, 5], 10 * absent[0])


def test_the_status_term_is_weighted_by_class(tiny, table):
    batch = hand_batch(tiny, table)
    torch.manual_seed(0)
    with torch.no_grad():
        outputs = Scanet(tiny, table)(batch)
    weight = [0.5, 2.0, 1.0, 3.0]
    got = float(scanet_loss(outputs, batch, tiny, weight)["status"])
    m = batch["part_mask"]
    w = torch.tensor(weight)
    want = np.mean(
        [float(F.cross_entropy(o["status"][m], batch["status"][m], weight=w)) for o in outputs]
    )
    assert got == pytest.approx(want, rel=1e-5)
    assert got != pytest.approx(float(scanet_loss(outputs, batch, tiny)["status"]), rel=1e-3)


def test_thresholds_reach_both_sides_of_one_half():
    assert min(t for t in THRESHOLDS if t is not None) < 0.5 < max(t for t in THRESHOLDS if t)
    p = np.array([0.6, 0.25, 0.1, 0.05])  # the argmax says correct
    assert decide_status(p) == "correct"
    assert decide_status(p, 0.3) == "position"  # below 0.5: "wrong" more often than the argmax
    q = np.array([0.3, 0.4, 0.2, 0.1])  # the argmax says position
    assert decide_status(q) == "position"
    assert decide_status(q, 0.9) == "correct"  # above 0.5: "wrong" more rarely


def test_learning_rate_warms_up_then_follows_its_schedule():
    assert optimiser_steps(10, 4) == 3 and optimiser_steps(8, 4) == 2
    constant = ScanetConfig()
    assert [lr_factor(constant, s, 10, 3) for s in (0, 15, 29)] == [1.0, 1.0, 1.0]
    warm = ScanetConfig(warmup=4)
    assert [lr_factor(warm, s, 10, 3) for s in range(5)] == [0.25, 0.5, 0.75, 1.0, 1.0]
    step = ScanetConfig(schedule="step", lr_drop=2, lr_decay=0.1)
    assert [lr_factor(step, s, 10, 3) for s in (0, 19, 20, 29)] == [1.0, 1.0, 0.1, 0.1]
    cosine = ScanetConfig(warmup=5, schedule="cosine")
    rates = [lr_factor(cosine, s, 10, 3) for s in range(30)]
    assert rates[4] == 1.0 == max(rates) and rates[-1] == pytest.approx(0.0, abs=1e-12)
    assert all(a >= b for a, b in zip(rates[4:], rates[5:], strict=False))
    assert rates[17] == pytest.approx(0.5 * (1 + math.cos(math.pi * 12 / 24)))


def test_training_steps_at_the_scheduled_rate_with_clipped_gradients(tiny, table):
    from benchmark.scanet.engine import Loop, train_one_epoch

    config = dataclasses.replace(tiny, clip=0.01, batch_size=2)
    data = [
        {k: v[i] for k, v in hand_batch(config, table, parts=(3,), seed=s).items()}
        for s in range(4)
        for i in range(1)
    ]
    data = [{k: v for k, v in d.items() if k != "part_mask"} for d in data]
    torch.manual_seed(0)
    model = Scanet(config, table)
    optimiser = torch.optim.AdamW(model.parameters(), lr=1.0)
    norms, rates = [], []
    step = optimiser.step

    def watched(*args, **kwargs):
        grads = [p.grad.norm() for p in model.parameters() if p.grad is not None]
        norms.append(float(torch.stack(grads).norm()))
        rates.append(optimiser.param_groups[0]["lr"])
        return step(*args, **kwargs)

    optimiser.step = watched
    loop = Loop(torch.device("cpu"))
    train_one_epoch(model, optimiser, data, config, loop, 0, progress=False, lr_at=lambda k: k + 1)
    assert rates == [1.0, 2.0] and max(norms) <= 0.01 * (1 + 1e-4)


def test_auc_is_the_share_of_wrong_right_pairs_ordered():
    rng = np.random.default_rng(0)
    scores = rng.integers(0, 5, 60) / 4.0  # many ties
    positive = rng.random(60) < 0.4
    pairs = [
        1.0 if a > b else 0.5 if a == b else 0.0
        for a in scores[positive]
        for b in scores[~positive]
    ]
    assert auc(scores, positive) == pytest.approx(np.mean(pairs))
    assert auc([0.1, 0.9], [False, True]) == 1.0 and auc([0.9, 0.1], [False, True]) == 0.0
    assert math.isnan(auc([0.3, 0.4], [True, True]))

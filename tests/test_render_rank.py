"""render-rank (docs/models/render-rank.md): candidates, features, labels, the replayed wrong
history, the ranker, the shipped model, and that it reads nothing render-compare does not."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.config import BenchConfig
from benchmark.correctors.render_compare import HARD_REASONS
from benchmark.renderrank.candidates import (
    FROM_RC,
    FROM_SWEEP,
    HARD,
    LOOSE,
    VALID,
    canonical_key,
    merge,
    sweep_rows,
    validity_classes,
)
from benchmark.renderrank.collect import collect_split, labels
from benchmark.renderrank.corrector import RenderRankCorrector, smallest
from benchmark.renderrank.features import FEATURES
from benchmark.renderrank.model import SHIPPED, load_model
from benchmark.renderrank.train import fit
from benchmark.replay import true_history, wrong_history
from benchmark.runner import run_benchmark, run_metrics
from benchmark.setwise import manual_noises
from benchmark.sources import generated_manuals
from legoeca.assembly import Assembly, Placement, Pose, same_pose
from legoeca.executors import ExecutorConfig
from legoeca.manual import ManualConfig
from legoeca.parts import default_catalog
from legoeca.plugins import PluginEnv
from legoeca.tools import open_tools

SIZE = 128
TINY = ManualConfig(min_steps=3, max_steps=4)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory, halves_dataset):
    """4 manuals of 3 steps at 128 px: 2 train, 2 val (master seed 3)."""
    from legoeca.noise import NoiseConfig

    noise = NoiseConfig.parse("gaussian:sigma=0/250,per=manual,copies=1")
    out = tmp_path_factory.mktemp("rank") / "data"
    return halves_dataset(
        out, steps=3, image_size=SIZE, manuals=4, seed=3, part_crop=16, noise=noise
    )


@pytest.fixture(scope="module")
def train_table(tiny_data):
    return collect_split(tiny_data, "train", run_seed=5)


@pytest.fixture(scope="module")
def tools():
    with open_tools(SIZE) as t:
        yield t


def test_features_are_deterministic_and_the_same_with_one_and_two_workers(tiny_data, train_table):
    again = collect_split(tiny_data, "train", run_seed=5, executor=ExecutorConfig(workers=2))
    assert train_table.x.shape[1] == len(FEATURES) and len(train_table.sizes) > 4
    assert np.isfinite(train_table.x).all()
    for a, b in zip(dataclasses.astuple(train_table), dataclasses.astuple(again), strict=True):
        np.testing.assert_array_equal(a, b)
    # both histories are there, and some groups hold a right candidate for a wrong part
    assert set(train_table.groups[:, 3]) == {0, 1}
    starts = train_table.starts()
    assert train_table.y.sum() > 0 and (train_table.y[starts] == 0).any()


def test_validity_classes_are_what_each_check_says_on_real_shapes():
    """The vectorised classes equal ``Assembly.check``'s reason, pose by pose, on the shapes
    of a real manual and poses all around them (every class must occur)."""
    catalog = default_catalog()
    manual = generated_manuals(1, 21)[0]
    rng = np.random.default_rng(1)
    seen = set()
    shape = Assembly(catalog)
    for step in manual.steps:
        for p in step.parts:
            rows = rng.integers([-30, -2, -30, 0], [30, 14, 30, 4], size=(150, 4))
            poses = [Pose.from_half(*(int(v) for v in r)) for r in rows]
            poses += [p.pose, dataclasses.replace(p.pose, yaw=(p.pose.yaw + 1) % 4)]
            got = validity_classes(shape, p.part_id, poses)
            reasons = [shape.check(p.part_id, q) for q in poses]
            want = [VALID if r is None else HARD if r in HARD_REASONS else LOOSE for r in reasons]
            assert got.tolist() == want
            seen |= set(want)
        for p in step.parts:
            shape.add(Placement(p.part_id, p.pose, p.color), check=False)
    assert seen == {VALID, LOOSE, HARD}


def test_the_sweep_is_every_extent_position_at_every_free_stud_height_and_yaw():
    """sweep_rows against its definition, written as loops, on the shapes of a real manual."""
    catalog = default_catalog()
    shape = Assembly(catalog)
    assert sweep_rows(shape, [0, 1], 8).shape == (0, 4)
    for step in generated_manuals(1, 22)[0].steps[:6]:
        for p in step.parts:
            shape.add(Placement(p.part_id, p.pose, p.color), check=False)
        halves = [q.pose.half for q in shape.placements]
        xs = [h[0] for h in halves]
        zs = [h[2] for h in halves]
        levels = sorted({int(s[1]) for s in shape.free_studs()} | {0})
        want = [
            (x, y, z, yaw)
            for y in levels
            for yaw in (0, 2, 3)
            for x in range(max(min(xs) - 5, -64), min(max(xs) + 5, 64) + 1)
            for z in range(max(min(zs) - 5, -64), min(max(zs) + 5, 64) + 1)
        ]
        assert [tuple(r) for r in sweep_rows(shape, [0, 2, 3], 5).tolist()] == want


@pytest.mark.parametrize("k", [1, 5, 24, 200])
def test_the_k_smallest_are_a_stable_sorts_first_k_ties_included(k):
    rng = np.random.default_rng(k)
    for _ in range(20):
        values = rng.integers(0, 12, 150).astype(np.float32)  # many ties, some at the cut
        values[rng.integers(0, 150, 5)] = np.inf
        want = np.argsort(values, kind="stable")[:k]
        assert smallest(values, k).tolist() == want.tolist()


def test_merging_keeps_every_planted_pose_once_per_symmetry_class():
    catalog = default_catalog()
    part = next(p for p in catalog if len(p.distinct_yaws) < 4)
    rng = np.random.default_rng(0)
    planted = [Pose.from_half(int(a), int(b), int(c), int(d)) for a, b, c, d in
               rng.integers([-20, 0, -20, 0], [20, 12, 20, 4], size=(60, 4))]  # fmt: skip
    # each planted pose again with every symmetry-equivalent yaw, spread over both groups
    twins = [
        dataclasses.replace(p, yaw=y)
        for p in planted
        for y in range(4)
        if part.yaws_equivalent(y, p.yaw)
    ]
    cands = merge(
        planted[0],
        [(FROM_RC, twins[::2], np.zeros(len(twins[::2]))),
         (FROM_SWEEP, planted + twins[1::2], np.zeros(len(planted) + len(twins[1::2])))],
        part.yaw_classes,
    )  # fmt: skip
    keys = [canonical_key(p, part.yaw_classes) for p in cands.poses]
    assert len(keys) == len(set(keys))  # no two rows the labeller would call the same pose
    for p in planted:
        assert any(same_pose(part, p, q) for q in cands.poses)
    assert cands.poses[0] == planted[0]


def test_a_true_pose_far_from_the_assembler_pose_is_a_candidate(tiny_data, tools):
    """The global sweep reaches a true pose the assembler's pose is nowhere near."""
    from legoeca.shards import open_dataset

    reader = open_dataset(tiny_data)
    step = next(s for s in true_history(reader, "train") if s.step == 2)
    env = PluginEnv(tools.renderer, tools.catalog, SIZE, {})
    found = []
    corrector = RenderRankCorrector(env, recorder=lambda v, i, c, x: found.append((i, c)))
    far = tuple(
        Pose.from_half(t.pose.half[0] + 14, t.pose.half[1] + 6, t.pose.half[2] - 14, t.pose.yaw)
        for t in step.truth
    )
    view = dataclasses.replace(
        step.view,
        parts=tuple(
            dataclasses.replace(p, pose=q) for p, q in zip(step.view.parts, far, strict=True)
        ),
    )
    corrector.correct(view)
    assert found
    for i, cands in found:
        lab = labels(dataclasses.replace(step, view=view), i, cands.poses, tools.catalog)
        assert lab[0] == 0 and lab.any(), f"part {i}: no true pose among the candidates"


def test_a_ranker_overfits_a_tiny_table(train_table):
    booster = fit(train_table, rounds=200, min_data_in_leaf=1, min_sum_hessian_in_leaf=1e-6)
    score = booster.predict(train_table.x)
    hits = total = 0
    for a, n in zip(train_table.starts(), train_table.sizes, strict=True):
        if train_table.y[a : a + n].any():
            total += 1
            hits += int(train_table.y[a + int(np.argmax(score[a : a + n]))])
    assert total > 3 and hits / total >= 0.95


def test_the_replayed_wrong_history_is_the_chain_identity_builds(tools):
    manuals = generated_manuals(2, 11, TINY)
    config = BenchConfig(
        "identity", image_size=SIZE, points_per_part=20, seed=11, isolation="in-process"
    )
    df, _ = run_metrics(run_benchmark(manuals, config, progress=False))
    noises = manual_noises(config.noise, config.seed, [m.seed for m in manuals])
    for manual, noise in zip(manuals, noises, strict=True):
        rows = df[df.manual == str(manual.seed)]
        built = Assembly(tools.catalog)
        for step in wrong_history(manual, tools, noise, config.seed, SIZE):
            got = rows[rows.step == step.step].sort_values("part")
            want = [(r.asm_x, r.asm_y, r.asm_z, r.asm_yaw) for r in got.itertuples()]
            poses = [(p.pose.x, p.pose.y, p.pose.z, p.pose.yaw) for p in step.view.parts]
            assert poses == want
            assert step.view.shape.placements == built.placements
            for p in step.view.parts:
                built.add(Placement(p.part_id, p.pose, p.color), check=False)


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped render-rank model")
def test_the_shipped_model_loads_and_a_one_manual_run_completes():
    model = load_model()
    assert tuple(model.booster.feature_name()) == FEATURES
    assert "val" in model.card and np.isfinite(model.margin)
    manuals = generated_manuals(1, 4, TINY)
    config = BenchConfig(
        "render-rank", image_size=SIZE, points_per_part=20, seed=4, isolation="in-process"
    )
    results = run_benchmark(manuals, config, progress=False)
    df, metrics = run_metrics(results)
    assert len(df) == sum(len(s.parts) for s in manuals[0].steps)
    assert 0.0 <= metrics["corrected"]["component_acc"] <= 1.0


def test_it_reads_nothing_but_render_compares_inputs(tools, tiny_data):
    """What a cheater would reach for: the manual's id and seed (to regenerate it), files
    (the dataset, the run's folders) and the optional inputs. render-rank's answer must not
    move when the id and seed do, it asks for no optional input, and the only files it opens
    are its model and card (and the code it imports)."""
    from legoeca.shards import open_dataset

    env = PluginEnv(tools.renderer, tools.catalog, SIZE, {})
    opened: list[str] = []
    watching = [False]

    def hook(event, args):
        if watching[0] and event == "open" and isinstance(args[0], str | Path):
            opened.append(str(args[0]))

    sys.addaudithook(hook)
    steps = [s for s in true_history(open_dataset(tiny_data), "val") if s.step > 0][:3]
    watching[0] = True
    try:
        corrector = RenderRankCorrector(env)
        answers = [corrector.correct(s.view) for s in steps]
        other = RenderRankCorrector(env)
        moved = [
            other.correct(dataclasses.replace(s.view, manual="x" * 16, seed=s.view.seed + 99))
            for s in steps
        ]
    finally:
        watching[0] = False
    assert answers == moved
    assert not corrector.needs
    code = {str(Path(p).resolve()) for p in (sys.prefix, sys.base_prefix)}
    repo = str(Path(__file__).resolve().parents[1])
    for path in opened:
        real = str(Path(path).resolve())
        allowed = real.startswith((*code, repo + "/benchmark", repo + "/legoeca", "/usr/"))
        assert allowed, f"render-rank opened {path}"
        assert not real.startswith(str(tiny_data)), f"render-rank read the dataset: {path}"

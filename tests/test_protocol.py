"""The setwise protocol: baselines give their known scores, nothing leaks ground truth, and
results do not depend on the worker count."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from benchmark.chamfer import chamfer_distance
from benchmark.correctors.base import StepView
from benchmark.errors import BenchError
from benchmark.metrics import chamfer_distance_twins
from benchmark.protocol import (
    BENCH_SEED_BASE,
    BenchConfig,
    bench_manual_seeds,
    generated_manuals,
    run_benchmark,
    run_metrics,
)
from legoeca.assembly import Placement, Pose
from legoeca.manual import Manual, ManualConfig
from legoeca.scene import scene_items

TINY = ManualConfig(min_steps=3, max_steps=4)
SIZE = 128


class PerturbingAssembler:
    """Test double: ground truth with seeded errors (it knows the manuals; a real one cannot).

    The manual is recognised by its camera, the step by the size of the shape it is given;
    each part gets a position error, a rotation error, both, or none, from a seeded draw.
    """

    name = "perturbing"

    def __init__(self, manuals: list[Manual], p_wrong: float = 0.5) -> None:
        self.manuals = manuals
        self.p_wrong = p_wrong

    def assemble(self, step) -> list[Pose]:
        cam = step.camera
        manual = next(
            m
            for m in self.manuals
            if m.camera.target == cam.target and m.camera.half_extent == cam.half_extent
        )
        sizes = np.cumsum([0] + [len(s.parts) for s in manual.steps])
        k = int(np.flatnonzero(sizes == len(step.shape))[0])
        out = []
        for i, gt in enumerate(manual.steps[k].parts):
            rng = np.random.default_rng([manual.seed, k, i])
            p = gt.pose
            if rng.random() < self.p_wrong:
                kind = int(rng.integers(3))
                dx = 1.0 if kind in (0, 2) else 0.0
                dyaw = 1 if kind in (1, 2) else 0
                p = Pose(p.x + dx, p.y, p.z, p.yaw + dyaw)
            out.append(p)
        return out


class Breaker:
    """Test corrector: moves every part by one stud, so every correct part is broken."""

    name = "breaker"
    needs: frozenset[str] = frozenset()

    def correct(self, view: StepView):
        return [
            ("position", Pose(p.pose.x + 1, p.pose.y, p.pose.z, p.pose.yaw)) for p in view.parts
        ]


BREAKER = Breaker()


class Inspector:
    """Test corrector (identity) that checks what it is shown: no ground truth anywhere, and
    renders of the predicted history, not of the true one."""

    name = "inspector"
    needs = frozenset({"assembly_image", "part_images", "voxels"})

    def __init__(self, manuals: list[Manual], renderer) -> None:
        self.manuals = {str(m.seed): m for m in manuals}
        self.renderer = renderer
        self.views = 0
        self.history_differed = 0

    def correct(self, view: StepView):
        allowed = {
            "manual",
            "step",
            "manual_image",
            "camera",
            "shape",
            "parts",
            "seed",
            "assembly_image",
            "part_images",
            "voxels",
        }
        assert {f.name for f in dataclasses.fields(view)} == allowed
        manual = self.manuals[view.manual]
        truth = manual.steps[view.step].parts
        cam = dataclasses.replace(manual.camera, width=SIZE, height=SIZE)
        # the manual image is the clean render of the true model after the step
        done = [p for s in manual.steps[: view.step + 1] for p in s.parts]
        expected = self.renderer.render(scene_items(done), cam, masks=False, depth=False).color
        assert np.array_equal(view.manual_image, expected)
        # the assembly image shows the predicted shape plus the assembler's poses
        placed = [Placement(p.part_id, p.pose, p.color) for p in view.parts]
        mine = self.renderer.render(
            scene_items(view.shape.placements + placed), cam, masks=False, depth=False
        ).color
        assert np.array_equal(view.assembly_image, mine)
        true_before = [p for s in manual.steps[: view.step] for p in s.parts]
        if view.shape.placements != true_before:
            self.history_differed += 1
            truth_img = self.renderer.render(
                scene_items(true_before + placed), cam, masks=False, depth=False
            ).color
            assert not np.array_equal(view.assembly_image, truth_img)
        assert len(view.part_images) == len(view.parts)
        assert np.array_equal(view.voxels[0], view.shape.occupancy())
        # no true pose of a wrongly placed part appears anywhere in the view
        shown = {p.pose for p in view.parts} | {p.pose for p in view.shape.placements}
        for gt, part in zip(truth, view.parts, strict=True):
            if gt.pose != part.pose:
                assert gt.pose not in shown or any(
                    q.pose == gt.pose for q in view.parts if q is not part
                )
        self.views += 1
        return [("correct", p.pose) for p in view.parts]


INSPECTOR: Inspector | None = None


@pytest.fixture(scope="module")
def manuals() -> list[Manual]:
    return generated_manuals(3, 5, TINY)


def run(manuals, corrector: str, workers: int = 1, p_wrong: float = 0.5, **kw):
    config = BenchConfig(
        corrector=corrector, image_size=SIZE, points_per_part=50, workers=workers, seed=3, **kw
    )
    results = run_benchmark(
        manuals, config, progress=False, assembler=PerturbingAssembler(manuals, p_wrong)
    )
    df, metrics = run_metrics(results)
    return results, df, metrics


def test_oracle_is_perfect(manuals):
    results, df, m = run(manuals, "oracle")
    assert m["corrected"]["component_acc"] == 1.0
    assert m["corrected"]["step_acc"] == 1.0
    assert m["corrected"]["cr"] == 1.0
    assert m["corrected"]["mpr"] == 0.0
    assert m["assembler"]["component_acc"] < 1.0
    assert all(r.ground_truth_used for r in results)
    assert (df["pred_status"] == df["asm_status"]).all()


def test_identity_changes_nothing(manuals):
    results, df, m = run(manuals, "identity")
    assert m["corrected"]["cr"] == 0.0 and m["corrected"]["mpr"] == 0.0
    for key in ("component_acc", "step_acc", "mtc", "cd"):
        assert m["corrected"][key] == m["assembler"][key]
    assert (df["asm_correct"] == df["alone_correct"]).all()
    assert (df["pred_status"] == "correct").all()
    assert not any(r.ground_truth_used for r in results)


def test_breaking_every_correct_part_gives_mpr_one(manuals):
    _, df, m = run(manuals, "test_protocol:BREAKER", p_wrong=0.3)
    assert m["corrected"]["mpr"] == 1.0
    assert (df["asm_correct"] == 1).any()


def test_corrector_never_sees_ground_truth(manuals):
    from legoeca.render.renderer import Renderer

    global INSPECTOR
    with Renderer(SIZE, SIZE) as renderer:
        INSPECTOR = Inspector(manuals, renderer)
        try:
            run(manuals, "test_protocol:INSPECTOR", p_wrong=0.6)
            assert INSPECTOR.views == sum(len(m.steps) for m in manuals)
            assert INSPECTOR.history_differed > 0  # the check above was exercised
        finally:
            INSPECTOR = None


def test_results_do_not_depend_on_worker_count(manuals):
    r1, df1, m1 = run(manuals, "random", workers=1)
    r2, df2, m2 = run(manuals, "random", workers=2)
    pd.testing.assert_frame_equal(df1, df2)
    assert m1 == m2
    assert [r.cd for r in r1] == [r.cd for r in r2]


def test_bench_seeds_are_disjoint_from_training_seeds():
    from legoeca.generate import split_of

    seeds = bench_manual_seeds(5, 2)
    assert min(seeds) >= BENCH_SEED_BASE
    assert all(split_of(s) == "test" for s in seeds)
    assert len(set(seeds) | set(bench_manual_seeds(5, 3))) == 10
    with pytest.raises(BenchError):
        bench_manual_seeds(0, 0)


def test_chamfer_twins_is_exact():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(300, 3)) * 100
    b = np.concatenate([a[:200], rng.normal(size=(50, 3)) * 100])
    twins_a = np.arange(300) < 200
    twins_b = np.arange(250) < 200
    assert chamfer_distance_twins(a, b, twins_a, twins_b) == chamfer_distance(a, b)


def test_bad_corrector_answers_are_errors(manuals):
    with pytest.raises(BenchError, match="decisions"):
        run(manuals[:1], "test_protocol:SHORT")


class Short:
    name = "short"
    needs: frozenset[str] = frozenset()

    def correct(self, view):
        return []


SHORT = Short()

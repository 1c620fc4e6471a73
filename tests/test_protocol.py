"""The setwise protocol: baselines give their known scores, nothing leaks ground truth, and
results do not depend on the worker count."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from benchmark.config import BenchConfig
from benchmark.correctors.base import StepView
from benchmark.errors import BenchError
from benchmark.runner import run_benchmark, run_metrics
from benchmark.sources import generated_manuals
from legoeca.assembly import Placement, Pose
from legoeca.manual import Manual, ManualConfig
from legoeca.scene import scene_items
from legoeca.seeds import BENCH_SEED_BASE, bench_manual_seeds, split_of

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
        self.manuals = manuals
        self.renderer = renderer
        self.views = 0
        self.history_differed = 0
        self.ids: dict[str, int] = {}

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
        # the manual is named by an opaque id, not its seed (found here by its camera)
        manual = next(
            m
            for m in self.manuals
            if m.camera.target == view.camera.target
            and m.camera.half_extent == view.camera.half_extent
        )
        assert str(manual.seed) not in view.manual and view.manual not in str(manual.seed)
        assert self.ids.setdefault(view.manual, manual.seed) == manual.seed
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
    """A run in-process (so test correctors can report back), unless ``isolation`` says."""
    kw.setdefault("isolation", "in-process")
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
    seeds = bench_manual_seeds(5, 2)
    assert min(seeds) >= BENCH_SEED_BASE
    assert all(split_of(s) == "test" for s in seeds)
    assert len(set(seeds) | set(bench_manual_seeds(5, 3))) == 10
    with pytest.raises(BenchError):
        generated_manuals(0, 0)


def test_generated_manuals_are_the_same_on_worker_processes():
    """Made on 2 local processes, the manuals are equal, pickle for pickle, in seed order."""
    import pickle

    one = generated_manuals(5, 7, TINY)
    two = generated_manuals(5, 7, TINY, workers=2)
    assert [m.seed for m in two] == bench_manual_seeds(5, 7)
    assert [pickle.dumps(m) for m in two] == [pickle.dumps(m) for m in one]


def test_bad_corrector_answers_are_errors(manuals):
    with pytest.raises(BenchError, match="decisions"):
        run(manuals[:1], "test_protocol:SHORT")


class Short:
    name = "short"
    needs: frozenset[str] = frozenset()

    def correct(self, view):
        return []


SHORT = Short()


# ------------------------------------------------------------------------- the seal


class Recorder:
    """Test corrector (identity) that records the manual ids and seeds it is shown."""

    name = "recorder"
    needs: frozenset[str] = frozenset()
    ids: list[str] = []
    seeds: list[int] = []

    def __init__(self, env) -> None:
        pass

    def correct(self, view: StepView):
        Recorder.ids.append(view.manual)
        Recorder.seeds.append(view.seed)
        return [("correct", p.pose) for p in view.parts]


def test_manual_id_is_opaque_fresh_and_never_written(manuals):
    Recorder.ids, Recorder.seeds = [], []
    results, df, _ = run(manuals, "test_protocol:Recorder")
    first = list(Recorder.ids)
    per_manual = [first[i] for i in np.cumsum([0] + [len(m.steps) for m in manuals[:-1]])]
    assert len(set(first)) == len(manuals) == len(set(per_manual))  # one id per manual
    for mid, m in zip(per_manual, manuals, strict=True):
        assert str(m.seed) not in mid and mid not in str(m.seed)
    text = df.to_csv() + repr([(r.manual, r.cd) for r in results])
    assert not any(mid in text for mid in first)  # the outputs name manuals by seed only
    Recorder.ids = []
    run(manuals, "test_protocol:Recorder")
    assert not set(first) & set(Recorder.ids)  # fresh per run
    seeds = set(Recorder.seeds)
    assert not seeds & {m.seed for m in manuals}


class EnvSpy:
    """Test corrector (identity) that keeps the renderer it was lent."""

    name = "env-spy"
    needs: frozenset[str] = frozenset()
    lent: list = []

    def __init__(self, env) -> None:
        EnvSpy.lent.append(env.renderer)

    def correct(self, view: StepView):
        return [("correct", p.pose) for p in view.parts]


def test_corrector_gets_a_renderer_that_never_drew_the_truth(manuals):
    from legoeca.render.renderer import Renderer

    made: list = []

    def factory(size: int):
        made.append(Renderer(size, size))
        return made[-1]

    EnvSpy.lent = []
    config = BenchConfig(
        corrector="test_protocol:EnvSpy", image_size=SIZE, points_per_part=5, isolation="in-process"
    )
    spy = PerturbingAssembler(manuals[:1])
    run_benchmark(manuals[:1], config, progress=False, assembler=spy, renderer_factory=factory)
    assert len(made) == 2 and len(EnvSpy.lent) == 1
    harness = made[0]  # open_tools makes the harness's renderer first
    assert EnvSpy.lent[0] is made[1] and EnvSpy.lent[0] is not harness


class Vandal:
    """Test corrector (identity) that writes into everything its view holds."""

    name = "vandal"
    needs = frozenset({"assembly_image", "part_images", "voxels"})

    def __init__(self, env) -> None:
        pass

    def correct(self, view: StepView):
        answer = [("correct", Pose(p.pose.x, p.pose.y, p.pose.z, p.pose.yaw)) for p in view.parts]
        view.manual_image[:] = 0
        view.assembly_image[:] = 0
        view.voxels[0][:] = True
        view.shape.add(Placement("3001", Pose(9, 0, 9, 0), 4), check=False)
        for p in view.parts:
            object.__setattr__(p.pose, "x", p.pose.x + 7)
        return answer


def test_writing_into_the_view_changes_nothing(manuals):
    _, df_identity, m_identity = run(manuals, "identity")
    _, df_vandal, m_vandal = run(manuals, "test_protocol:Vandal")
    pd.testing.assert_frame_equal(df_identity, df_vandal)
    assert m_identity == m_vandal


@pytest.mark.slow
def test_sandboxed_corrector_scores_as_in_process(manuals):
    for spec in ("random", "oracle"):
        r_in, df_in, m_in = run(manuals[:2], spec)
        r_box, df_box, m_box = run(manuals[:2], spec, isolation="sandbox")
        pd.testing.assert_frame_equal(df_in, df_box)
        assert m_in == m_box
        assert {r.isolation for r in r_in} == {"in-process"}
        assert {r.isolation for r in r_box} <= {"namespaces", "process"}
        assert all(r.ground_truth_used == (spec == "oracle") for r in r_box)


def test_refused_answers_name_the_corrector_and_field(manuals):
    with pytest.raises(BenchError, match=r"corrector 'off-grid': decision 0 \(\w+\): pose"):
        run(manuals[:1], "test_protocol:OffGrid", isolation="sandbox")


class OffGrid:
    name = "off-grid"
    needs: frozenset[str] = frozenset()

    def __init__(self, env) -> None:
        pass

    def correct(self, view):
        return [("position", Pose(p.pose.x + 200, p.pose.y, p.pose.z, 0)) for p in view.parts]


def test_invalid_corrected_share_counts_invalid_placements(manuals):
    from benchmark.metrics import invalid_corrected_share

    _, df, _ = run(manuals, "test_protocol:BREAKER", p_wrong=0.3)
    share = invalid_corrected_share(df)
    assert share == 1 - df["cor_valid"].mean() and 0 < share <= 1
    assert invalid_corrected_share(df.drop(columns="cor_valid")) is None


def test_per_part_columns_come_from_the_chain_table(manuals):
    from benchmark.chains import CHAINS, row_columns
    from benchmark.metrics import PER_PART_COLUMNS

    _, df, m = run(manuals, "identity")
    declared = {c for chain in CHAINS for c in chain.columns}
    assert declared <= set(df.columns)
    assert set(df.columns) - declared - set(PER_PART_COLUMNS) == {"color"}
    assert row_columns(df.columns) == {"assembler": "alone_correct", "corrected": "cor_correct"}
    assert row_columns(PER_PART_COLUMNS)["assembler"] == "asm_correct"


# ------------------------------------------------------------------------- CR/MPR ties


def _twin_manual() -> Manual:
    """A base brick, then a step adding two identical 1x2 plates at different places."""
    from legoeca.assembly import Assembly
    from legoeca.camera import Camera

    base = Placement("3001", Pose(0, 0, 0, 0), 4)
    twins = [Placement("3023", Pose(-1, 3, 0.5, 1), 1), Placement("3023", Pose(1, 3, 0.5, 1), 1)]
    shape = Assembly.from_placements([base, *twins])
    camera = Camera.fit_points(shape.vertices_ldu(), width=SIZE, height=SIZE)
    from legoeca.manual import Step

    return Manual(2**40 + 12345, [Step([base]), Step(twins)], camera, TINY)


WRONG = Pose(4, 3, 4, 1)


class TwinAssembler:
    """Step 1: part 0 wrong (off at WRONG), part 1 at part 0's true place (correct)."""

    name = "twin"

    def __init__(self, env) -> None:
        pass

    def assemble(self, step):
        if len(step.shape) == 0:
            return [Pose(0, 0, 0, 0)]
        return [WRONG, Pose(-1, 3, 0.5, 1)]


class PileOn:
    """Moves the wrong part onto the place the identical part already holds correctly."""

    name = "pile-on"
    needs: frozenset[str] = frozenset()

    def __init__(self, env) -> None:
        pass

    def correct(self, view):
        if len(view.parts) == 1:
            return [("correct", view.parts[0].pose)]
        return [("position", view.parts[1].pose), ("correct", view.parts[1].pose)]


def test_piling_a_wrong_part_onto_its_twin_is_no_fix_and_no_break():
    config = BenchConfig(
        corrector="test_protocol:PileOn", image_size=SIZE, points_per_part=5, isolation="sandbox"
    )
    results = run_benchmark(
        [_twin_manual()], config, progress=False, assembler="test_protocol:TwinAssembler"
    )
    df, m = run_metrics(results)
    step = df[df.step == 1]
    assert list(step.asm_correct) == [0, 1]
    assert m["corrected"]["cr"] == 0.0 and m["corrected"]["mpr"] == 0.0
    assert list(step.cor_correct) == [0, 1]  # the unchanged part stays right

"""What the harness refuses: assembler answers (legoeca.step) and corrector answers
(benchmark.answers), each with a one-line error naming who answered and the field."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.answers import check_answer
from benchmark.errors import BenchError
from legoeca.assemblers.base import StepPart
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.parts import default_catalog
from legoeca.step import AnswerError, Prediction, assemble
from legoeca.tools import Tools

PARTS = (StepPart("3001", 4), StepPart("3003", 1))


def shape() -> Assembly:
    s = Assembly(default_catalog())
    s.add(Placement("3001", Pose(0, 0, 0, 0), 4))
    return s


def tampered(**fields) -> Pose:
    """A Pose whose fields were overwritten after construction (bypassing its own checks)."""
    pose = Pose(1, 3, 0, 0)
    for k, v in fields.items():
        object.__setattr__(pose, k, v)
    return pose


def test_a_good_answer_passes():
    answer = [("correct", Pose(0, 3, 0, 0)), ("position", Pose(1.5, 3, -2, 3))]
    statuses, poses = check_answer(answer, shape(), PARTS, "mine")
    assert statuses == ("correct", "position") and poses[1] == Pose(1.5, 3, -2, 3)


@pytest.mark.parametrize(
    ("answer", "message"),
    [
        (None, "returned NoneType, not a list"),
        ([("correct", Pose(0, 3, 0, 0))], "returned 1 decisions for 2 parts"),
        ([("correct", Pose(0, 3, 0, 0))] * 3, "returned 3 decisions for 2 parts"),
        (["ab", ("correct", Pose(0, 3, 0, 0))], "decision 0 (3001): 'ab' is not a (status"),
        ([("ok", Pose(0, 3, 0, 0))] * 2, "decision 0 (3001): status 'ok' is not one of"),
        ([("correct", Pose(0, 3, 0, 0)), ("correct", None)], "decision 1 (3003): pose: None"),
        ([("correct", (0, 3, 0, 0))] * 2, "decision 0 (3001): pose: (0, 3, 0, 0) is not a Pose"),
        ([("correct", tampered(x=0.3))] * 2, "pose: x 0.3 is not a multiple of 0.5 stud"),
        ([("correct", tampered(z=float("nan")))] * 2, "pose: z nan is not a multiple"),
        ([("correct", tampered(y=1.5))] * 2, "pose: y 1.5 is not a whole number of plates"),
        ([("correct", tampered(yaw=4))] * 2, "pose: yaw 4 is not an int 0-3"),
        ([("correct", tampered(yaw=True))] * 2, "pose: yaw True is not an int 0-3"),
        ([("correct", Pose(80, 3, 0, 0))] * 2, "the part would leave the 130³ grid"),
        ([("correct", Pose(0, -20, 0, 0))] * 2, "the part would leave the 130³ grid"),
        ([("correct", Pose(0, 200, 0, 0))] * 2, "the part would leave the 130³ grid"),
    ],
)
def test_bad_corrector_answers_name_corrector_and_field(answer, message):
    with pytest.raises(BenchError) as err:
        check_answer(answer, shape(), PARTS, "mine")
    text = str(err.value)
    assert text.startswith("corrector 'mine'") and message in text and "\n" not in text


def test_grid_check_refuses_exactly_the_poses_that_leave_the_grid():
    s = shape()
    part = s.catalog["3003"]
    outcomes = set()
    for hx in range(50, 70):
        for yaw in range(4):
            pose = Pose(hx / 2, 3, 0, yaw)
            vox = s.part_voxels(part, pose)
            inside = bool(vox.min() >= 0 and vox.max() < 130)
            answer = [("correct", Pose(0, 3, 0, 0)), ("correct", pose)]
            try:
                check_answer(answer, s, PARTS, "mine")
                accepted = True
            except BenchError:
                accepted = False
            assert accepted == inside, pose
            outcomes.add(accepted)
    assert outcomes == {True, False}  # the edge was crossed


class Answers:
    """Test assembler returning a fixed answer."""

    name = "fixed"

    def __init__(self, answer) -> None:
        self.answer = answer

    def assemble(self, step):
        step.shape.add(Placement("3001", Pose(5, 0, 5, 0), 4), check=False)  # private copy
        return self.answer


def tools(answer) -> Tools:
    return Tools(default_catalog(), None, Answers(answer), 32)


@pytest.mark.parametrize(
    ("answer", "message"),
    [
        (None, "assembler 'fixed' returned NoneType, not a list of Pose"),
        ([Pose(0, 3, 0, 0)], "assembler 'fixed' returned 1 poses for 2 parts"),
        ([Pose(0, 3, 0, 0), None], "pose of part 1 (3003): None is not a Pose"),
        ([Pose(0, 3, 0, 0), tampered(x=0.25)], "pose of part 1 (3003): x 0.25 is not"),
    ],
)
def test_bad_assembler_answers_are_one_error(answer, message):
    with pytest.raises(AnswerError) as err:
        assemble(tools(answer), np.zeros((4, 4, 3), np.uint8), shape(), PARTS, None)
    assert message in str(err.value)


def test_assembler_works_on_a_private_copy():
    s = shape()
    poses = assemble(tools([Pose(0, 3, 0, 0)] * 2), None, s, PARTS, None)
    assert len(s) == 1 and poses == (Pose(0, 3, 0, 0),) * 2


class CountingRenderer:
    """Test renderer that counts what it is asked to draw."""

    def __init__(self) -> None:
        self.renders = 0
        self.parts = 0

    def render(self, items, camera, **kw):
        self.renders += 1
        return type("R", (), {"color": np.zeros((2, 2, 3), np.uint8)})

    def render_part(self, item, camera, crop=None, **kw):
        self.parts += 1
        return type("R", (), {"color": np.zeros((crop or 2, crop or 2, 3), np.uint8)})


def test_prediction_computes_each_output_only_when_asked():
    r = CountingRenderer()
    t = Tools(default_catalog(), r, None, 32)
    s = shape()
    pred = Prediction(t, None, s, PARTS, (Pose(0, 3, 0, 0), Pose(3, 3, 0, 1)))
    assert r.renders == r.parts == 0
    assert [p.color for p in pred.placements] == [4, 1]
    assert len(pred.shape_after) == 3 and len(s) == 1
    assert r.renders == r.parts == 0
    pred.render()
    assert (r.renders, r.parts) == (1, 0)
    crops = pred.part_images(crop=8)
    assert (r.renders, r.parts) == (1, 2) and crops[0].shape == (8, 8, 3)

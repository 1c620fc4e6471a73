"""Replayed histories of a manual: what a corrector would be shown at each step, with the
ground truth beside it, for training correctors (docs/models/render-rank.md, "Training data").

Two kinds of history:

- :func:`true_history`: the ground-truth shape before each step with the assembler's stored
  answers of a generated dataset (``legoeca generate``: the assembler was given the true
  shape), read through :mod:`legoeca.shards.reader`;
- :func:`wrong_history`: the benchmark's chain, walked as :mod:`benchmark.setwise` walks it:
  step k's noisy image (the benchmark's own noise stream of a run seed) and the history so far
  go to the assembler, and its answers (or a corrector's, when ``correct`` is given) are what
  step k + 1 builds on. With no corrector it is exactly the chain an ``identity`` run builds
  on the same manuals, so after the first slip every later step sits on a wrong history.

Each step comes out as a :class:`ReplayStep`: the corrector's inputs (clean manual image,
camera, predicted shape, listed parts, assembler poses) and, apart, the step's true parts.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.correctors.base import StepView, ViewPart
from benchmark.setwise import manual_noises, noisy_steps
from benchmark.sources import with_image_size
from benchmark.tracks import DEFAULT_TRACK, get_track
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.camera import Camera
from legoeca.manual import Manual
from legoeca.noise import NoiseConfig
from legoeca.step import assemble, listed_parts
from legoeca.tools import Tools

__all__ = ["ReplayStep", "chain_noises", "true_history", "wrong_history"]


@dataclass(frozen=True)
class ReplayStep:
    """One step as a corrector sees it (``view``), the step's true parts, and which history."""

    manual_seed: int
    step: int
    history: str  # "true" or "wrong"
    view: StepView
    truth: tuple[Placement, ...]


def make_view(
    manual_seed: int,
    step: int,
    image: np.ndarray,
    camera: Camera,
    shape: Assembly,
    truth: list[Placement] | tuple[Placement, ...],
    poses: tuple[Pose, ...],
) -> StepView:
    """The StepView of a step: the listed parts at ``poses`` on a copy of ``shape``."""
    parts = tuple(ViewPart(p.part_id, p.color, pose) for p, pose in zip(truth, poses, strict=True))
    return StepView(f"replay-{manual_seed}", step, image, camera, shape.copy(), parts, step)


def true_history(
    dataset,
    split: str = "train",
    image_size: int | None = None,
    copies: int = 1,
    seeds: set[int] | None = None,
) -> Iterator[ReplayStep]:
    """The examples of one split of a dataset (a :class:`legoeca.shards.DatasetReader`) on
    the true history: at most ``copies`` noisy copies per step, in stored order (only the
    manuals ``seeds``, when given)."""
    manuals = {e.seed: e.manual for e in dataset.manual_entries(split)}
    shapes: dict[tuple[int, int], Assembly] = {}
    seen: dict[tuple[int, int], int] = {}
    for ex in dataset.examples(split):
        key = (ex.manual_seed, ex.step)
        if seeds is not None and ex.manual_seed not in seeds:
            continue
        if seen.get(key, 0) >= copies:
            continue
        seen[key] = seen.get(key, 0) + 1
        manual = manuals[ex.manual_seed]
        if image_size is not None:
            manual = with_image_size(manual, image_size)
        if key not in shapes:
            shapes.clear()
            shapes[key] = _shape_before(manual, ex.step)
        truth = tuple(manual.steps[ex.step].parts)
        view = make_view(
            ex.manual_seed, ex.step, ex.manual_image(), manual.camera, shapes[key], truth,
            ex.predicted,
        )  # fmt: skip
        yield ReplayStep(ex.manual_seed, ex.step, "true", view, truth)


def _shape_before(manual: Manual, step: int) -> Assembly:
    """The ground-truth shape before ``step`` (unchecked, as the generator built it)."""
    from legoeca.parts import default_catalog

    placed = [p for s in manual.steps[:step] for p in s.parts]
    return Assembly.from_placements(placed, default_catalog(), check=False)


def chain_noises(
    seeds: Sequence[int], run_seed: int, noise: str | None = None
) -> list[NoiseConfig]:
    """The noise of each manual of a benchmark run of ``run_seed`` over ``seeds``, as the
    benchmark draws it (:func:`benchmark.setwise.manual_noises`); by default the `eca` track's
    calibrated noise."""
    return manual_noises(noise or get_track(DEFAULT_TRACK).noise, run_seed, list(seeds))


def wrong_history(
    manual: Manual,
    tools: Tools,
    noise: NoiseConfig,
    run_seed: int,
    image_size: int = 512,
    track: str = "eca",
    correct: Callable[[StepView], tuple[Pose, ...]] | None = None,
) -> Iterator[ReplayStep]:
    """The benchmark's chain on one manual (``noise`` is the manual's own, as
    :func:`chain_noises` gives it): the assembler on the history so far,
    then ``correct`` (default: keep the assembler's poses, the ``identity`` chain)."""
    manual = with_image_size(manual, image_size)
    camera = manual.camera
    history = Assembly(tools.catalog)
    for k, step, clean, noisy in noisy_steps(manual, tools, noise, run_seed, track):
        truth = tuple(step.parts)
        poses = assemble(tools, noisy, history, listed_parts(list(truth)), camera)
        view = make_view(manual.seed, k, clean, camera, history, truth, poses)
        yield ReplayStep(manual.seed, k, "wrong", view, truth)
        if correct is not None:
            poses = tuple(correct(view))
        for gt, pose in zip(truth, poses, strict=True):
            history.add(Placement(gt.part_id, pose, gt.color), check=False)

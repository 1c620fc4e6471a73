"""The setwise sequential protocol of legoeca-bench, one manual at a time
(docs/reference/protocol.md).

This is the part of the benchmark a reviewer must trust; it reads top to bottom. For each
test manual the chains of :mod:`benchmark.chains` start from an empty shape and walk its
steps in order:

- step k's noisy manual image and the *corrected* history go to the assembler
  (:func:`legoeca.step.assemble`): the ``shown`` chain, what the corrector is shown;
- the corrector sees a :class:`StepView` of that (:mod:`benchmark.views`: clean or noisy
  manual image, the predicted shape, the assembler's poses, an opaque manual id) and answers
  one (status, Pose) per part, checked by :mod:`benchmark.answers`; its poses are the
  ``corrected`` chain and are added to the corrected history;
- the ``alone`` chain gives the assembler its own history, nobody correcting (the paper's
  "MEPNet" row). While both histories are equal the assembler is called once for both (it
  is a pure function of its input); they split at the first step the corrector changes.

The manual image of step k is the clean render of the ground-truth model after step k (that
is the manual), in the drawing style of the run's track (:mod:`benchmark.tracks`); the noisy
copy is drawn once per (run seed, manual, step), so all chains see the same noisy image, at
the manual's noise (:func:`manual_noises`, drawn over the run's manuals before any is run).
Poses go into a history as they are, unchecked (``Assembly.add(check=False)``): what was
answered is what the shape becomes; whether each corrected pose was a valid placement on the
corrected history is recorded (``cor_valid``). Each chain's poses are matched to the ground
truth per part type with :func:`legoeca.labels.match_and_label`; the corrected poses with
``prefer`` = the matches of the poses the corrector was shown, so where identical parts tie, a
part the corrector left alone keeps its match (moving a wrong part onto the place its twin
holds correctly is no fix and no break). The ground truth stays in this module: a corrector
gets it only through the documented oracle channel (``correct_with_truth``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.answers import check_answer
from benchmark.chains import ALONE, CHAINS, CORRECTED, SHOWN, Chain
from benchmark.chamfer import manual_chamfer
from benchmark.config import BenchConfig
from benchmark.correctors.base import StepTruth, StepView, uses_ground_truth
from benchmark.sources import manual_id, with_image_size
from benchmark.tracks import get_track
from benchmark.views import opaque_manual_id, step_view
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.labels import Label, match_and_label
from legoeca.manual import Manual
from legoeca.noise import NoiseConfig, apply_noise
from legoeca.plugins import name_of
from legoeca.seeds import bench_noise_rng, bench_sigma_rng, cd_sampling_seed, corrector_seed
from legoeca.step import Prediction, assemble, listed_parts
from legoeca.tools import Tools


@dataclass
class ManualResult:
    """What one manual produced: one row per part per step, the Chamfer distances, timing."""

    manual: str
    rows: list[dict]
    cd: dict[str, float]
    seconds: float
    cpu_seconds: float
    ground_truth_used: bool
    isolation: str  # how the corrector was isolated: its ``sandbox``, else "in-process"
    noise_sigma: float | None  # the sigma of every step's noise; None when drawn per step


def manual_noises(noise: str, run_seed: int, manual_seeds: Sequence[int]) -> list[NoiseConfig]:
    """The noise of each of a run's manuals, in the order given (docs/reference/protocol.md, "One
    sigma per manual").

    Sigma drawn per step: ``noise`` itself for every manual. ``per=manual``: one sigma per
    manual, *stratified* over the run: each manual draws two uniforms from
    :func:`legoeca.seeds.bench_sigma_rng`; the first ranks the manuals, and rank r of n takes
    the quantile (r + second) / n of the sigma distribution. So every level (or every n-th of
    the range) gets its share of the manuals to within one, not a binomial share, and the
    draw depends on the set of manuals and the run seed, not on their order.
    """
    config = NoiseConfig.parse(noise)
    if config.per == "step":
        return [config] * len(manual_seeds)
    draws = {s: bench_sigma_rng(run_seed, s).random(2) for s in manual_seeds}
    ranked = sorted(set(manual_seeds), key=lambda s: (draws[s][0], s))
    n = len(ranked)
    fixed = {s: config.at_quantile((r + draws[s][1]) / n) for r, s in enumerate(ranked)}
    return [fixed[s] for s in manual_seeds]


def noisy_steps(
    manual: Manual, tools: Tools, noise: NoiseConfig, run_seed: int, track: str
) -> Iterator[tuple[int, Any, np.ndarray, np.ndarray]]:
    """(k, step, clean image, the assembler's noisy copy) of each step of ``manual`` (at its
    image size): drawn one at a time in ``track``'s style, the noise from the benchmark's stream
    of ``run_seed`` (docs/reference/protocol.md, "Noise"). The chain of a run and the replayed
    chains of :mod:`benchmark.replay` both walk it."""
    from legoeca.scene import step_images

    images = step_images(manual, tools.renderer, tools.catalog, get_track(track).drawing())
    for k, step in enumerate(manual.steps):
        clean = next(images)
        noisy, _ = apply_noise(clean, bench_noise_rng(run_seed, manual.seed, k), noise)
        yield k, step, clean, noisy


def run_manual(
    manual: Manual, config: BenchConfig, tools: Tools, corrector: Any, noise: NoiseConfig
) -> ManualResult:
    """Walk one manual's steps through every chain; return its rows and Chamfer distances.
    ``noise`` is the manual's own (:func:`manual_noises`: under ``per=manual``
    its sigma is fixed for every step)."""
    t0, c0 = time.perf_counter(), time.process_time()
    manual = with_image_size(manual, config.image_size)
    catalog, camera = tools.catalog, manual.camera
    hidden_id = opaque_manual_id()  # what the corrector calls this manual
    # one image at a time: when the corrected shape is the truth, the assembler's shape before
    # is the frame just drawn, and the renderer answers it without drawing (`reuse`)
    steps = noisy_steps(manual, tools, noise, config.seed, config.track)
    history = {c.history: Assembly(catalog) for c in CHAINS}  # one shape per history
    corrected_history, alone_history = history[CORRECTED.history], history[ALONE.history]
    rows: list[dict] = []
    for k, step, clean, noisy in steps:
        truth = step.parts
        parts = listed_parts(truth)
        # the assembler, on the corrected history (shown) and on its own (alone)
        shown = Prediction(
            tools,
            camera,
            corrected_history,
            parts,
            assemble(tools, noisy, corrected_history, parts, camera),
        )
        if corrected_history.placements == alone_history.placements:
            alone_poses = shown.poses
        else:
            alone_poses = assemble(tools, noisy, alone_history, parts, camera)
        shown_labels = match_and_label(catalog, truth, shown.poses)
        # the corrector
        view = step_view(
            hidden_id,
            k,
            clean if config.corrector_view == "clean" else noisy,
            camera,
            shown,
            corrector_seed(config.seed, manual.seed, k),
            frozenset(getattr(corrector, "needs", frozenset())),
        )
        answer = _ask(corrector, view, shown_labels)
        statuses, corrected = check_answer(answer, corrected_history, parts, name_of(corrector))
        labels = {
            SHOWN: shown_labels,
            # ties keep the match the corrector was shown (docs/reference/protocol.md, "Matching")
            CORRECTED: match_and_label(
                catalog, truth, corrected, prefer=[lab.truth_index for lab in shown_labels]
            ),
            ALONE: (
                shown_labels
                if alone_poses is shown.poses
                else match_and_label(catalog, truth, alone_poses)
            ),
        }
        valid = _add_step(corrected_history, truth, corrected)
        _add_step(alone_history, truth, alone_poses)
        mid = manual_id(manual)
        for i, gt in enumerate(truth):
            rows.append(
                _row(mid, k, i, gt, {c: labels[c][i] for c in CHAINS}, statuses[i], valid[i])
            )
    truth_shape = Assembly.from_placements(manual.placements, catalog, check=False)
    shapes = {"assembler": alone_history, "corrected": corrected_history}
    cd = manual_chamfer(truth_shape, shapes, config.points_per_part, cd_sampling_seed(config.seed))
    return ManualResult(
        manual_id(manual),
        rows,
        cd,
        time.perf_counter() - t0,
        time.process_time() - c0,
        uses_ground_truth(corrector),
        str(getattr(corrector, "sandbox", "in-process")),
        noise.fixed_sigma,
    )


def _ask(corrector: Any, view: StepView, shown_labels: list[Label]) -> Any:
    """The corrector's raw answer; the oracle alone gets the truth, through its own channel."""
    if uses_ground_truth(corrector):
        truth = StepTruth(
            tuple(lab.correct for lab in shown_labels), tuple(lab.status for lab in shown_labels)
        )
        return corrector.correct_with_truth(view, truth)
    return corrector.correct(view)


def _add_step(shape: Assembly, truth: list[Placement], poses: tuple[Pose, ...]) -> list[bool]:
    """Add a step's poses unchecked, in order; return whether each was a valid placement."""
    valid = []
    for gt, pose in zip(truth, poses, strict=True):
        valid.append(shape.check(gt.part_id, pose) is None)
        shape.add(Placement(gt.part_id, pose, gt.color), check=False)
    return valid


def _row(
    mid: str, k: int, i: int, gt: Placement, labels: dict[Chain, Label], pred: str, valid: bool
) -> dict:
    """One per_part.csv row: the part, its matched true pose, then each chain's columns."""
    truth = labels[SHOWN].correct
    row: dict[str, Any] = {"manual": mid, "step": k, "part": i, "part_id": gt.part_id}
    row["color"] = gt.color
    row.update({"gt_x": truth.x, "gt_y": truth.y, "gt_z": truth.z, "gt_yaw": truth.yaw})
    for chain in CHAINS:
        lab = labels[chain]
        p = lab.predicted
        values = [p.x, p.y, p.z, p.yaw, lab.status, int(lab.status == "correct")]
        if chain.records_validity:
            values.append(int(valid))
        row.update(zip(chain.columns, values, strict=True))
    row["pred_status"] = pred
    return row

"""The ``render-rank`` corrector (docs/models/render-rank.md): render-compare's search and
passes, with a learned ranker in place of its hand-set decision.

For each part, the candidates of :mod:`.candidates` (the current pose, render-compare's
finalists, a global sweep) get the features of :mod:`.features`; the ranker scores them and
the part moves to the best-scored one only when it beats the current pose's score by the
margin (chosen on development seeds with the setwise chain, recorded on the model's card).
It sees exactly what render-compare sees: the manual image, camera, predicted shape, parts
and the lent renderer and catalog; the model file is package data or ``-o model=PATH``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.correctors.base import CorrectorEnv, StepView
from benchmark.correctors.features import COMPARES
from benchmark.correctors.render_compare import (
    Frame,
    RenderCompareConfig,
    RenderCompareCorrector,
    visible_errors,
)
from legoeca.assembly import Assembly, Pose
from legoeca.plugins import Option

from .candidates import FROM_RC, FROM_SWEEP, Candidates, merge, sweep_rows, validity_classes
from .features import feature_matrix, terms
from .model import RankModel, load_model

#: Records one part's candidates and features instead of deciding (the trainer's collector).
Recorder = Callable[[StepView, int, Candidates, np.ndarray], None]


@dataclass(frozen=True)
class RankConfig:
    """render-rank's own knobs: the global sweep's reach, cheap-pass sample and size."""

    sweep_margin: int = 8  # half studs around the predicted shape's extent
    sweep_samples: int = 24  # sprite pixels per candidate in the sweep's cheap pass
    sweep_keep: int = 24  # sweep candidates scored exactly


OPTIONS = (
    Option("model", Path, help="a trained model file RUN/render-rank.txt (default: shipped)"),
    Option(
        "margin",
        float,
        bounds=(-100.0, 100.0),
        help="move when the top score beats the current pose's by this (default: the card's)",
    ),
    Option(
        "compare",
        default=RenderCompareConfig.compare,
        choices=COMPARES,
        help="compare raw rgb pixels, or robust features a drawing style moves little",
    ),
)


class RenderRankCorrector(RenderCompareCorrector):
    """render-compare's search, scored by a ranker trained on LEGO-ECA."""

    name = "render-rank"
    OPTIONS = OPTIONS

    def __init__(
        self,
        env: CorrectorEnv,
        model: RankModel | None = None,
        rank: RankConfig | None = None,
        recorder: Recorder | None = None,
    ) -> None:
        super().__init__(env)
        self.rank = rank or RankConfig()
        self.recorder = recorder
        self.model = model
        if model is None and recorder is None:
            self.model = load_model(env.options.get("model"))
        given = env.options.get("margin")
        self.margin = float(given) if given is not None else getattr(self.model, "margin", 0.0)

    def _best(
        self, view: StepView, i: int, current: Pose, shape: Assembly, frame: Frame
    ) -> Pose | None:
        cands, x = self.table(view, i, current, shape, frame)
        if self.recorder is not None:
            self.recorder(view, i, cands, x)
            return None
        if len(cands.poses) < 2:
            return None
        score = self.model.booster.predict(x, num_threads=1)  # one part: threads only spin
        top = 1 + int(np.argmax(score[1:]))
        if score[top] - score[0] > self.margin:
            return cands.poses[top]
        return None

    def table(
        self, view: StepView, i: int, current: Pose, shape: Assembly, frame: Frame
    ) -> tuple[Candidates, np.ndarray]:
        """Part i's merged candidates (row 0 the current pose) and their feature matrix."""
        cfg, rk = self.config, self.rank
        cam = view.camera
        part_id, color = view.parts[i].part_id, view.parts[i].color
        part = shape.catalog[part_id]
        scored = self.scored(view, i, current, shape, frame)
        groups = []
        rc_pose = None
        if scored is not None:
            rc_pose = self.decide(scored, shape, part_id)
            finals = [p for _, p in scored.finals]
            groups.append((FROM_RC, finals, scored.rough[scored.order]))
        rows = sweep_rows(shape, part.distinct_yaws, rk.sweep_margin)
        if len(rows):
            rough = np.full(len(rows), np.inf, np.float32)
            for yaw in part.distinct_yaws:
                sel = np.flatnonzero(rows[:, 3] == yaw)
                key = (part_id, color, yaw)
                rough[sel] = self._rough(view, key, rows[sel], frame, rk.sweep_samples)
            keep = smallest(rough, rk.sweep_keep)
            poses = [Pose.from_half(*(int(v) for v in rows[k])) for k in keep]
            groups.append((FROM_SWEEP, poses, rough[keep]))
        cands = merge(current, groups, part.yaw_classes)
        known = scored.errors if scored is not None else {}  # render-compare's exact pass
        t = np.empty((len(cands.poses), 7))
        seen: dict[tuple, int] = {}
        validity = validity_classes(shape, part_id, cands.poses)
        offsets = np.empty((len(cands.poses), 4))
        hx0, y0, hz0 = current.half
        for r, pose in enumerate(cands.poses):
            placed = self.sprites.place(cam, (part_id, color, pose.yaw), pose)
            at = (id(placed.sprite), placed.top, placed.left, placed.depth_shift)
            if at not in seen:
                seen[at] = r
                got = known[at] if at in known else visible_errors(placed, frame, cfg.depth_tol)
                t[r] = terms(placed, got, cfg.margin_unit)
            else:
                t[r] = t[seen[at]]
            hx, y, hz = pose.half
            offsets[r] = (
                hx - hx0,
                y - y0,
                hz - hz0,
                float(not part.yaws_equivalent(pose.yaw, current.yaw)),
            )
        rc_row = None
        if rc_pose is not None:
            rc_row = next(
                (r for r, p in enumerate(cands.poses) if p.half == rc_pose.half
                 and part.yaws_equivalent(p.yaw, rc_pose.yaw)),
                None,
            )  # fmt: skip
        sprite = self.sprites.place(cam, (part_id, color, current.yaw), current).sprite
        bad = frame.error > cfg.margin_unit
        context = {
            "sprite_px": float(sprite.size),
            "twins": float(sum(p.part_id == part_id for p in view.parts) - 1),
            "broken": float(bad.mean()),
            "rest_total": float(frame.error.sum()),
        }
        need = cfg.margin * cfg.margin_unit * max(sprite.size, 1)
        x = feature_matrix(
            t, cands.rough, cands.sources, validity, offsets, rc_row, need, context,
            cfg.margin_unit,
        )  # fmt: skip
        return cands, x


def smallest(values: np.ndarray, k: int) -> np.ndarray:
    """``np.argsort(values, kind="stable")[:k]`` without sorting all of ``values``: the k
    smallest by a partition, ties at the cut taken in index order, then sorted stably."""
    if len(values) <= k:
        return np.argsort(values, kind="stable")
    kth = np.partition(values, k - 1)[k - 1]
    below = np.flatnonzero(values < kth)
    pick = np.concatenate([below, np.flatnonzero(values == kth)[: k - len(below)]])
    return pick[np.argsort(values[pick], kind="stable")]


def render_rank_corrector(env: CorrectorEnv) -> RenderRankCorrector:
    """The render-rank corrector with the shipped model (or ``-o model=PATH``)."""
    return RenderRankCorrector(env)


render_rank_corrector.OPTIONS = OPTIONS  # type: ignore[attr-defined]

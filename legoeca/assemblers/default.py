"""The default assembler: training-free render-and-compare with MEPNet-style lifting.

For one step: render the shape before with the step's camera, compare it with the (noisy)
manual image to get per-colour evidence maps, enumerate the placements that connection
alignments allow (`lifting`), score each against the evidence (`scoring`), and keep the
best-scoring valid one. Parts are placed greedily, best score first, each added to a working
copy of the shape so that later parts can sit on earlier ones; the pixels a placed part
explains stop counting for the others. Never returns fewer poses than parts: when no valid
candidate exists the best-scoring pose is returned anyway.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..assembly import Assembly, Placement, Pose
from ..camera import Camera
from ..parts import Part
from .base import StepInput
from .evidence import Before, Evidence, level_index
from .kept import KeptScores, pixel_box
from .lifting import connection_candidates, ground_candidates
from .scoring import Footprint, footprint, pad, pixel_boxes, score_points
from .table import ScoreTable, TableStore
from .templates import HALF_UNITS_LDU, Projection, Template, render_template


@dataclass(frozen=True)
class DefaultAssemblerConfig:
    """Knobs of the default assembler (pixels are working-resolution pixels)."""

    work_size: int = 512  # longest image side used internally
    blur: float = 0.0  # Gaussian blur sigma (px) of both images before comparing
    tau_color: float = 40.0  # colour-match width, 0..255 RGB distance
    tau_change: float = 24.0  # change-detection width, 0..255 RGB distance
    roi_margin: int = 48  # px (per 512) evaluated around the changed pixels
    depth_tol: float = 6.0  # LDU a point may lie behind the shape so far and still show
    max_checks: int = 64  # validity checks per part before falling back
    ground_radius: int = 20  # half studs searched around the evidence on an empty shape


@dataclass(frozen=True)
class _Step:
    """What the search of one step works with."""

    step: StepInput
    ev: Evidence
    proj: Projection
    maps: dict[int, ScoreTable]  # LDraw colour -> evidence (levels, padded h * w) in -1..1
    depth: np.ndarray  # (h + 2, w + 2) eye distance of the shape before, padded with 0


class DefaultAssembler:
    """Places a step's parts from the manual image alone (plus the shape before and camera).

    `renderer` is a `legoeca.render.Renderer` used to draw the shape before; without one, the
    assembler makes its own (sized like the step's image) on first use and owns it.
    """

    name = "default"

    def __init__(self, config: DefaultAssemblerConfig | None = None, renderer=None) -> None:
        self.config = config or DefaultAssemblerConfig()
        self._renderer = renderer
        self._owns_renderer = False
        self._templates: dict[tuple, Template] = {}
        self._last_before: tuple | None = None
        self._tables = TableStore()  # the score tables' memory, reused by each call

    # -- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        """Close the renderer if this assembler made it."""
        if self._owns_renderer and self._renderer is not None:
            self._renderer.close()
        self._renderer, self._owns_renderer = None, False

    def __enter__(self) -> DefaultAssembler:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the protocol ---------------------------------------------------------------------------
    def assemble(self, step: StepInput) -> list[Pose]:
        """One pose per entry of `step.parts`, in that order."""
        rows = self._greedy(self._context(step))
        return [Pose.from_half(*(int(v) for v in r)) for r in rows]

    # -- search ---------------------------------------------------------------------------------
    def _context(self, step: StepInput) -> _Step:
        """Evidence maps and camera maps of one step."""
        cfg = self.config
        cam = step.camera
        scale = min(1.0, cfg.work_size / max(cam.width, cam.height))
        work_cam = replace(
            cam, width=max(1, round(cam.width * scale)), height=max(1, round(cam.height * scale))
        )
        ev = Evidence.build(
            step.image,
            self._before(step.shape, cam, (work_cam.width, work_cam.height)),
            cfg.blur,
            cfg.tau_color,
            cfg.tau_change,
            round(cfg.roi_margin * work_cam.width / 512),
        )
        colors = sorted({p.color for p in step.parts})
        maps = {c: ev.score_table(c, self._tables, i) for i, c in enumerate(colors)}
        depth = pad(ev.depth, 0.0).reshape(ev.depth.shape[0] + 2, -1)
        return _Step(step, ev, Projection.of(work_cam), maps, depth)

    def _greedy(self, ctx: _Step) -> list[np.ndarray]:
        """Place parts one at a time, the best-scoring part type first; a placed part's pixels
        stop counting for later parts of its colour (its colour's table changes in place)."""
        parts = ctx.step.parts
        maps = ctx.maps
        depth = ctx.depth.copy()
        shape = ctx.step.shape.copy()
        kept: dict[tuple[str, int], KeptScores] = {}  # scores from earlier rounds, per group
        rows: list[np.ndarray | None] = [None] * len(parts)
        remaining = list(range(len(parts)))
        while remaining:
            groups = sorted({(parts[i].part_id, parts[i].color) for i in remaining})
            best = None
            for pid, col in groups:
                cands = self._candidates(ctx, shape, pid, maps[col], depth, kept, (pid, col))
                row, ok, score = self._first_valid(shape, pid, cands)
                if best is None or (ok, score) > (best[1], best[2]):
                    best = (row, ok, score, pid, col)
            row, _, _, pid, col = best
            i = next(j for j in remaining if (parts[j].part_id, parts[j].color) == (pid, col))
            rows[i] = row
            remaining.remove(i)
            fp = self._footprint(ctx, pid, row, maps[col], depth)
            _explain(maps[col], fp, depth)
            if len(fp.pixels):
                box = pixel_box(fp.pixels, depth.shape[1])
                for scores in kept.values():
                    scores.touch(box)
            shape.add(Placement(pid, _pose(row), col), check=False)
        return [r for r in rows if r is not None]

    # -- internals ------------------------------------------------------------------------------
    def _renderer_for(self, cam: Camera):
        """The renderer given at construction, or this assembler's own (made on first use)."""
        if self._renderer is None:
            from ..render import Renderer

            self._renderer = Renderer(cam.width, cam.height)
            self._owns_renderer = True
        return self._renderer

    def _before(self, shape: Assembly, cam: Camera, size: tuple[int, int]) -> Before:
        """The render of the shape before at the working size: drawn once for the noisy
        copies of a step (the last shape seen is kept, keyed on its placements and camera)."""
        key = (tuple(shape.placements), cam, size)
        hit = self._last_before
        if hit is not None and hit[0] == key and hit[1] is shape.catalog:
            return hit[2]
        from ..scene import scene_items

        r = self._renderer_for(cam)
        rcam = replace(cam, width=r.width, height=r.height)
        items = scene_items(shape.placements, shape.catalog)
        res = r.render(items, rcam, color=True, masks=False, depth=True, reuse=True)
        before = Before.of(res.color, res.depth, size)
        self._last_before = (key, shape.catalog, before)
        return before

    def _template(self, part: Part, yaw: int, cam: Camera) -> tuple[Template, np.ndarray]:
        """The part's template for this view direction (drawn once, then cached) and the
        evidence level of each of its surface points."""
        key = (part.id, yaw, round(cam.elevation, 6), round(cam.azimuth, 6))
        hit = self._templates.get(key)
        if hit is None:
            t = render_template(part, yaw, cam, self._renderer_for(cam))
            hit = (t, level_index(t.shade))
            self._templates[key] = hit
        return hit

    def _footprint(
        self, ctx: _Step, part_id: str, row: np.ndarray, table: ScoreTable, depth: np.ndarray
    ) -> Footprint:
        t, levels = self._template(ctx.step.shape.catalog[part_id], int(row[3]), ctx.step.camera)
        return footprint(t.points, levels, row, table, depth, ctx.proj, self.config.depth_tol)

    def _candidates(
        self,
        ctx: _Step,
        shape: Assembly,
        part_id: str,
        evidence: ScoreTable,
        depth: np.ndarray,
        kept: dict[tuple[str, int], KeptScores] | None = None,
        group: tuple[str, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pose rows of one part on `shape`, best first, and their scores.
        `evidence` is the table of the part's colour, as placed parts of it left it. Given
        `kept`, the scores kept for `group` there are reused where still valid, and the new
        scores replace them (`kept.KeptScores`)."""
        cfg = self.config
        part = shape.catalog[part_id]
        yaws = part.distinct_yaws
        if len(shape):
            poses, votes = connection_candidates(shape, part, yaws)
        else:
            poses, votes = np.zeros((0, 4), np.int32), np.zeros(0, np.int64)
        if not len(poses):  # the ground search reads every level
            poses, votes = ground_candidates(
                ctx.proj,
                evidence.full().max(axis=0).reshape(ctx.depth.shape)[1:-1, 1:-1],
                part,
                yaws,
                cfg.ground_radius,
            )
        scores = np.zeros(len(poses), np.float32)
        boxes = np.empty((len(poses), 4), np.int64)
        old = kept.get(group) if kept is not None else None
        found, at = old.lookup(poses) if old is not None else (np.zeros(len(poses), bool), None)
        if found.any():
            scores[found], boxes[found] = old.scores[at[found]], old.boxes[at[found]]
        for yaw in yaws:
            sel = (poses[:, 3] == yaw) & ~found
            if sel.any():
                t, levels = self._template(part, yaw, ctx.step.camera)
                scores[sel] = score_points(
                    t.points, levels, poses[sel], evidence, depth, ctx.proj, cfg.depth_tol
                )
                boxes[sel] = pixel_boxes(t.points, poses[sel], ctx.proj, depth.shape)
        if kept is not None:
            kept[group] = KeptScores.of(poses, scores, boxes)
        key_depth = ctx.proj.depth(poses[:, :3] * HALF_UNITS_LDU + np.array(part.keypoint))
        # best score, then most votes, then nearer the eye, then the pose itself (determinism)
        order = np.lexsort(
            (poses[:, 3], poses[:, 2], poses[:, 1], poses[:, 0], key_depth, -votes, -scores)
        )
        return poses[order], scores[order]

    def _first_valid(
        self, shape: Assembly, part_id: str, cands: tuple[np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, bool, float]:
        """The best-scoring valid candidate, or the best-scoring one when none is valid."""
        poses, scores = cands
        for k in range(min(len(poses), self.config.max_checks)):
            if shape.check(part_id, _pose(poses[k])) is None:
                return poses[k], True, float(scores[k])
        return poses[0], False, float(scores[0])


def _pose(row: np.ndarray) -> Pose:
    return Pose.from_half(int(row[0]), int(row[1]), int(row[2]), int(row[3]))


def _explain(own: ScoreTable, fp: Footprint, depth: np.ndarray) -> None:
    """A placed part explains the pixels it covers that showed its colour: they turn neutral
    in its colour's evidence `own`; its depth joins the working depth map."""
    own.explain(fp.pixels[fp.values > 0])
    d = depth.ravel()
    cur = d[fp.pixels]
    d[fp.pixels] = np.where((cur == 0) | (fp.depth < cur), fp.depth, cur)

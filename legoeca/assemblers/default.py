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
from .base import StepInput, StepPart
from .evidence import Evidence
from .lifting import connection_candidates, ground_candidates
from .scoring import Footprint, footprint, score_candidates
from .templates import Projection, Template, build_template


@dataclass(frozen=True)
class DefaultAssemblerConfig:
    """Knobs of the default assembler (pixels are working-resolution pixels)."""

    work_size: int = 256  # longest image side used internally
    blur: float = 1.0  # Gaussian blur sigma (px) of both images before comparing
    tau_color: float = 40.0  # colour-match width, 0..255 RGB distance
    tau_change: float = 24.0  # change-detection width, 0..255 RGB distance
    depth_tol: float = 6.0  # LDU a point may lie behind the shape so far and still show
    max_checks: int = 64  # validity checks per part before falling back
    ground_radius: int = 20  # half studs searched around the evidence on an empty shape


@dataclass(frozen=True)
class _Choice:
    """The chosen placement of one part type and what it explains."""

    score: float
    pose: Pose
    valid: bool
    row: np.ndarray  # (hx, y, hz, yaw)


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
        cfg = self.config
        cam = step.camera
        scale = cfg.work_size / max(cam.width, cam.height)
        work_cam = replace(cam, width=max(1, round(cam.width * scale)),
                           height=max(1, round(cam.height * scale)))
        before = self._render_before(step.shape, cam)
        ev = Evidence.build(step.image, before.color, before.depth,
                            (work_cam.width, work_cam.height), cfg.blur, cfg.tau_color,
                            cfg.tau_change)
        proj = Projection.of(work_cam)
        maps = {c: ev.score_map(c) for c in sorted({p.color for p in step.parts})}
        depth = ev.depth.copy()
        shape = step.shape.copy()
        poses: list[Pose | None] = [None] * len(step.parts)
        remaining = list(range(len(step.parts)))
        while remaining:
            groups = sorted({(step.parts[i].part_id, step.parts[i].color) for i in remaining})
            choices = [(self._choose(shape, StepPart(pid, col), maps[col], depth, proj, cam),
                        pid, col) for pid, col in groups]
            best, pid, col = max(choices, key=lambda c: (c[0].valid, c[0].score))
            i = next(j for j in remaining if (step.parts[j].part_id, step.parts[j].color)
                     == (pid, col))
            poses[i] = best.pose
            remaining.remove(i)
            part = shape.catalog[pid]
            fp = footprint(self._template(part, best.pose.yaw, cam), best.row, depth, proj,
                           cfg.depth_tol)
            _explain(maps, col, fp, depth)
            shape.add(Placement(pid, best.pose, col), check=False)
        return [p for p in poses if p is not None]

    # -- internals ------------------------------------------------------------------------------
    def _render_before(self, shape: Assembly, cam: Camera):
        """Colour and depth of the shape before, at the renderer's size."""
        from ..scene import scene_items

        r = self._renderer
        if r is None or (self._owns_renderer and (r.width, r.height) != (cam.width, cam.height)):
            self.close()
            from ..render import Renderer

            self._renderer = r = Renderer(cam.width, cam.height)
            self._owns_renderer = True
        rcam = replace(cam, width=r.width, height=r.height)
        return r.render(scene_items(shape.placements, shape.catalog), rcam, color=True,
                        masks=False, depth=True)

    def _template(self, part: Part, yaw: int, cam: Camera) -> Template:
        key = (part.id, yaw, round(cam.elevation, 6), round(cam.azimuth, 6))
        t = self._templates.get(key)
        if t is None:
            t = build_template(part, yaw, cam.direction)
            self._templates[key] = t
        return t

    def _choose(self, shape: Assembly, sp: StepPart, evidence: np.ndarray, depth: np.ndarray,
                proj: Projection, cam: Camera) -> _Choice:
        """The best-scoring valid placement of one part (or the best-scoring one if none)."""
        cfg = self.config
        part = shape.catalog[sp.part_id]
        yaws = part.distinct_yaws
        if len(shape):
            poses, votes = connection_candidates(shape, part, yaws)
        else:
            poses, votes = np.zeros((0, 4), np.int32), np.zeros(0, np.int64)
        if not len(poses):
            poses, votes = ground_candidates(proj, evidence, part, yaws, cfg.ground_radius)
        scores = np.zeros(len(poses), np.float32)
        for yaw in yaws:
            sel = poses[:, 3] == yaw
            if sel.any():
                scores[sel] = score_candidates(self._template(part, yaw, cam), poses[sel],
                                               evidence, depth, proj, cfg.depth_tol)
        key_depth = proj.depth(poses[:, :3] * np.array([10.0, 8.0, 10.0])
                               + np.array(part.keypoint))
        # best score, then most votes, then nearer the eye, then the pose itself (determinism)
        order = np.lexsort((poses[:, 3], poses[:, 2], poses[:, 1], poses[:, 0], key_depth,
                            -votes, -scores))
        for idx in order[: cfg.max_checks]:
            pose = Pose.from_half(*(int(v) for v in poses[idx]))
            if shape.check(sp.part_id, pose) is None:
                return _Choice(float(scores[idx]), pose, True, poses[idx])
        idx = order[0]
        return _Choice(float(scores[idx]), Pose.from_half(*(int(v) for v in poses[idx])), False,
                       poses[idx])


def _explain(maps: dict[int, np.ndarray], color: int, fp: Footprint, depth: np.ndarray) -> None:
    """A placed part explains the pixels it covers that showed its colour: they turn neutral
    for every later part; its depth joins the working depth map."""
    own = maps[color].ravel()
    hit = fp.pixels[own[fp.pixels] > 0]
    for m in maps.values():
        m.ravel()[hit] = 0.0
    d = depth.ravel()
    cur = d[fp.pixels]
    d[fp.pixels] = np.where((cur == 0) | (fp.depth < cur), fp.depth, cur)

"""The ``render-compare`` corrector: training-free, by rendering alternatives and comparing.

For each part of the step, the image the predicted scene would have with the part at a pose p
is compared with the manual image. Only the part's own pixels change between alternatives, so
the comparison reduces to a sum over the pixels the part would cover and show:

    dE(p) = sum over visible pixels q of part at p of  |S_p(q) - M(q)|^2 - |R(q) - M(q)|^2

where M is the manual image, R the render of everything else (the predicted shape before the
step plus the step's other parts at their current poses) and S_p the part's own shaded pixels.
dE < 0 means the part at p explains the manual better than what lies behind it. The squared
error keeps dE unbiased under zero-mean pixel noise, so the same rule serves the noisy view.

Alternatives are every placement that mates a connection point of the part with a free one
of the predicted shape (all distinct yaws), plus lattice poses within a few studs of the
assembler's pose at the heights of the shape's free studs (ground poses on an empty shape).
A cheap pass on a subsample of the part's pixels (occlusion ignored) keeps the best few;
those are scored exactly (occlusion by depth). The best *valid* one replaces the assembler's
pose only if it beats it by a margin proportional to the part's pixel count, which keeps
correct parts in place (low MPR). A *loose* pose (overlapping nothing but not locked on,
which happens when the part it sits on was misplaced in an earlier step) needs twice that
margin over both the assembler's pose and the best valid one. Parts are revisited once if
anything moved. The part's pixels come from sprites (``sprites.py``): rendered once per
type, colour and yaw, pasted at the nearest pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legoeca.assemblers.lifting import connection_candidates
from legoeca.assembly import Assembly, Placement, Pose, pose_status
from legoeca.scene import scene_items

from .base import CorrectorEnv, Decision, StepView
from .sprites import Placed, SpriteCache

BIG = np.float32(3 * 255.0**2)  # cost of a pixel that falls outside the image
HARD_REASONS = ("overlaps the shape", "outside the 130³ grid", "below the ground")


@dataclass(frozen=True)
class RenderCompareConfig:
    """Knobs of render-compare: search sizes and the decision margin."""

    sample_points: int = 96  # pixels of a sprite used by the cheap first pass
    finalists: int = 40  # candidates scored exactly per part
    margin: float = 0.15  # required gain, as a fraction of (part pixels x MARGIN_UNIT)
    margin_unit: float = 3 * 40.0**2  # squared RGB error of a clearly wrong pixel
    loose_factor: float = 2.0  # extra margin (x margin) for a pose that does not lock on
    loose_radius: int = 6  # half studs searched around the current pose at free-stud heights
    loose_levels: int = 9  # plates above or below the current pose searched that way
    depth_tol: float = 2.0  # LDU a part may lie behind the rest and still show
    ground_radius: int = 8  # half studs searched around the assembler's pose on the ground
    passes: int = 2


class RenderCompareCorrector:
    """Checks each part against the manual by rendering it and its alternatives."""

    name = "render-compare"
    needs: frozenset[str] = frozenset()

    def __init__(self, env: CorrectorEnv, config: RenderCompareConfig | None = None) -> None:
        if env.renderer is None:
            raise ValueError("render-compare needs a renderer")
        self.env = env
        self.config = config or RenderCompareConfig()
        self.sprites = SpriteCache(env.renderer, env.catalog)

    def correct(self, view: StepView) -> list[Decision]:
        cam = view.camera
        catalog = view.shape.catalog
        manual = view.manual_image.astype(np.float32)
        poses = [p.pose for p in view.parts]
        keys = [(p.part_id, p.color, y) for p in view.parts for y in range(4)]
        self.sprites.prefetch(cam, keys)
        before = self.env.renderer.render(
            scene_items(view.shape.placements, catalog), cam, color=True, masks=False, depth=True
        )
        base_color = before.color.astype(np.float32)
        base_depth = before.depth.astype(np.float32)
        for _ in range(self.config.passes):
            moved = False
            for i, part in enumerate(view.parts):
                others = [j for j in range(len(poses)) if j != i]
                rest_c, rest_d = base_color.copy(), base_depth.copy()
                for j in others:
                    placed = self.sprites.place(cam, self._key(view, j, poses[j]), poses[j])
                    _paste(rest_c, rest_d, placed, self.config.depth_tol)
                rest_err = np.sum((rest_c - manual) ** 2, axis=-1)
                shape = view.shape.copy()
                for j in others:
                    shape.add(
                        Placement(view.parts[j].part_id, poses[j], view.parts[j].color), check=False
                    )
                best = self._best(view, i, poses[i], shape, manual, rest_err, rest_d)
                if best is not None and not _same(catalog, part.part_id, best, poses[i]):
                    poses[i] = best
                    moved = True
            if not moved:
                break
        out: list[Decision] = []
        for part, pose in zip(view.parts, poses, strict=True):
            status = pose_status(catalog[part.part_id], part.pose, pose)
            out.append((status, part.pose if status == "correct" else pose))
        return out

    # -- one part -------------------------------------------------------------------------------
    def _key(self, view: StepView, i: int, pose: Pose) -> tuple[str, int, int]:
        return (view.parts[i].part_id, view.parts[i].color, pose.yaw)

    def _best(
        self,
        view: StepView,
        i: int,
        current: Pose,
        shape: Assembly,
        manual: np.ndarray,
        rest_err: np.ndarray,
        rest_depth: np.ndarray,
    ) -> Pose | None:
        """The alternative that beats the current pose by the margin, else None.

        A valid placement is preferred; a *loose* one (it overlaps nothing but does not lock
        onto the predicted shape, typically because the part it sits on was misplaced in an
        earlier step) is taken only if it beats the best valid one by a second margin."""
        cfg = self.config
        cam = view.camera
        part_id, color = view.parts[i].part_id, view.parts[i].color
        part = shape.catalog[part_id]
        cands = self._candidates(shape, part, current)
        if not len(cands):
            return None
        rough = np.full(len(cands), np.inf, np.float32)
        table = np.concatenate([manual.reshape(-1, 3), rest_err.reshape(-1, 1)], axis=1)
        for yaw in part.distinct_yaws:
            sel = np.flatnonzero(cands[:, 3] == yaw)
            if len(sel):
                rough[sel] = self._rough(
                    view, (part_id, color, yaw), cands[sel], table, rest_err.shape
                )
        order = np.argsort(rough, kind="stable")[: cfg.finalists]
        scored = []
        for idx in order:
            pose = Pose.from_half(*(int(v) for v in cands[idx]))
            placed = self.sprites.place(cam, (part_id, color, pose.yaw), pose)
            scored.append((_delta(placed, manual, rest_err, rest_depth, cfg.depth_tol), pose))
        placed = self.sprites.place(cam, (part_id, color, current.yaw), current)
        here = _delta(placed, manual, rest_err, rest_depth, cfg.depth_tol)
        need = cfg.margin * cfg.margin_unit * max(int(placed.sprite.mask.sum()), 1)
        valid = loose = None
        for score, pose in sorted(scored, key=lambda s: (s[0], s[1])):
            if score > here - need or (valid is not None and loose is not None):
                break
            reason = shape.check(part_id, pose)
            if reason is None:
                valid = valid or (score, pose)
            elif reason not in HARD_REASONS:
                loose = loose or (score, pose)
        if loose is not None and loose[0] <= here - cfg.loose_factor * need:
            if valid is None or loose[0] < valid[0] - cfg.loose_factor * need:
                return loose[1]
        return None if valid is None else valid[1]

    def _candidates(self, shape: Assembly, part, current: Pose) -> np.ndarray:
        """Rows (hx, y, hz, yaw): connection-mated placements (or ground poses on an empty
        shape), plus lattice poses near the current one at the heights of free studs."""
        yaws = part.distinct_yaws
        rows = []
        if len(shape):
            rows.append(connection_candidates(shape, part, yaws)[0])
            span = self.config.loose_levels
            levels = {
                int(v) for v in shape.free_studs()[:, 1] if abs(int(v) - current.y) <= span
            } | {current.y}
            r = self.config.loose_radius
        else:
            levels, r = {0}, self.config.ground_radius
        hx, _, hz = current.half
        d = np.arange(-r, r + 1)
        gx, gz = (g.ravel() for g in np.meshgrid(hx + d, hz + d, indexing="ij"))
        for y in sorted(levels):
            for yaw in yaws:
                rows.append(np.column_stack([gx, np.full(gx.size, y), gz, np.full(gx.size, yaw)]))
        poses = np.unique(np.concatenate(rows).astype(np.int32), axis=0)
        return poses[poses[:, 1] >= 0]

    def _rough(
        self,
        view: StepView,
        key: tuple[str, int, int],
        rows: np.ndarray,
        table: np.ndarray,
        size: tuple[int, int],
    ) -> np.ndarray:
        """Cheap dE of many candidates of one yaw: a pixel subsample, occlusion ignored.

        ``table`` holds, per pixel (row-major), the manual's RGB and the rest's error."""
        sprite = self.sprites.get(view.camera, key)
        ys, xs = np.nonzero(sprite.mask)
        if not len(ys):
            return np.zeros(len(rows), np.float32)
        step = max(1, len(ys) // self.config.sample_points)
        ys, xs = ys[::step], xs[::step]
        colors = sprite.color[ys, xs]  # (P, 3)
        px, _ = self.sprites.project(rows[:, :3] * np.array([10.0, 8.0, 10.0]))
        tops = np.rint(px[:, 1] - sprite.origin[1]).astype(np.int64)
        lefts = np.rint(px[:, 0] - sprite.origin[0]).astype(np.int64)
        h, w = size
        rr = tops[:, None] + ys[None, :]
        cc = lefts[:, None] + xs[None, :]
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        flat = np.clip(rr, 0, h - 1) * w + np.clip(cc, 0, w - 1)
        got = table[flat]  # (N, P, 4)
        own = np.sum((colors[None, :, :] - got[..., :3]) ** 2, axis=-1)
        gain = np.where(inside, own - got[..., 3], BIG)
        return gain.sum(axis=1) * step


def _same(catalog, part_id: str, a: Pose, b: Pose) -> bool:
    return pose_status(catalog[part_id], a, b) == "correct"


def _window(placed: Placed, shape: tuple[int, int]):
    """Image and sprite slices of a pasted sprite, clipped to the image (None if outside)."""
    h, w = placed.sprite.mask.shape
    r0, c0 = max(placed.top, 0), max(placed.left, 0)
    r1, c1 = min(placed.top + h, shape[0]), min(placed.left + w, shape[1])
    if r1 <= r0 or c1 <= c0:
        return None
    img = np.s_[r0:r1, c0:c1]
    spr = np.s_[r0 - placed.top : r1 - placed.top, c0 - placed.left : c1 - placed.left]
    return img, spr


def _visible(placed: Placed, spr, depth: np.ndarray, tol: float) -> np.ndarray:
    """The sprite's pixels in front of `depth` (background is infinitely far)."""
    s = placed.sprite
    d = s.depth[spr] + np.float32(placed.depth_shift)
    return s.mask[spr] & ((depth == 0) | (d < depth + tol))


def _paste(color: np.ndarray, depth: np.ndarray, placed: Placed, tol: float) -> None:
    """Draw a sprite into a colour/depth pair with the depth test (in place)."""
    win = _window(placed, depth.shape)
    if win is None:
        return
    img, spr = win
    vis = _visible(placed, spr, depth[img], tol)
    color[img][vis] = placed.sprite.color[spr][vis]
    depth[img][vis] = (placed.sprite.depth[spr] + np.float32(placed.depth_shift))[vis]


def _delta(
    placed: Placed, manual: np.ndarray, rest_err: np.ndarray, rest_depth: np.ndarray, tol: float
) -> float:
    """Exact dE of one pasted sprite (module docstring); pixels off the image cost BIG."""
    s = placed.sprite
    total = float(s.mask.sum())
    win = _window(placed, rest_depth.shape)
    if win is None:
        return total * float(BIG)
    img, spr = win
    vis = _visible(placed, spr, rest_depth[img], tol)
    inside = float(s.mask[spr].sum())
    own = np.sum((s.color[spr][vis] - manual[img][vis]) ** 2, axis=-1)
    return float(own.sum() - rest_err[img][vis].sum()) + (total - inside) * float(BIG)

"""The ``render-compare`` corrector: training-free, by rendering alternatives and comparing.

For each part of the step, the image the predicted scene would have with the part at a pose p
is compared with the manual image. Only the part's own pixels change between alternatives, so
the comparison reduces to a sum over the pixels the part would cover and show:

    dE(p) = sum over visible pixels q of part at p of  |S_p(q) - M(q)|^2 - |R(q) - M(q)|^2

where M is the manual image, R the render of everything else (the predicted shape before the
step plus the step's other parts at their current poses) and S_p the part's own shaded pixels.
dE < 0 means the part at p explains the manual better than what lies behind it. The squared
error keeps dE unbiased under zero-mean pixel noise, so the same rule serves the noisy view.

Candidates (docs/models/render-compare.md, "Candidates and the margin"): placements that mate
a connection point with a free one of the predicted shape, and lattice poses near the
assembler's at free-stud heights; a cheap pass keeps the best few, scored exactly; the best
valid one replaces the assembler's pose only past a margin per sprite pixel (twice that for a
loose pose); parts are revisited once if anything moved. Sprites: ``sprites.py``.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np

from legoeca.assemblers.lifting import connection_candidates
from legoeca.assembly import Assembly, Placement, Pose, pose_status
from legoeca.plugins import Option
from legoeca.scene import scene_items

from .base import CorrectorEnv, Decision, StepView
from .features import COMPARES, features, paper_of
from .sprites import Placed, SpriteCache

#: What a corrector built on render-compare may use (docs/reference/public-api.md).
__all__ = [
    "BIG",
    "HARD_REASONS",
    "Frame",
    "RenderCompareConfig",
    "RenderCompareCorrector",
    "visible_errors",
]

BIG = np.float32(3 * 255.0**2)  # cost of a pixel that falls outside the image
BITS = 20  # bits per coordinate when candidate rows are packed into one int64
CHUNK = 256  # fewest candidate offsets the cheap pass scores together (more for small samples)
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
    compare: str = "rgb"  # what is compared: raw RGB or style-robust features (features.py)


@dataclass(frozen=True)
class Scored:
    """One part's search (``RenderCompareCorrector.scored``)."""

    cands: np.ndarray  # candidate rows (hx, y, hz, yaw)
    rough: np.ndarray  # their cheap dE
    order: np.ndarray  # the finalists' indices
    finals: list[tuple[float, Pose]]  # the finalists' exact (dE, pose)
    here: float  # the current pose's exact dE
    need: float  # the margin it must be beaten by
    placed: Placed  # the current pose's sprite
    errors: dict[tuple, tuple | None]  # visible_errors of each exact paste, by paste position


class RenderCompareCorrector:
    """Checks each part against the manual by rendering it and its alternatives."""

    name = "render-compare"
    needs: frozenset[str] = frozenset()
    OPTIONS = (
        Option(
            "compare",
            default=RenderCompareConfig.compare,
            choices=COMPARES,
            help="compare raw rgb pixels, or robust features a drawing style moves little",
        ),
    )

    def __init__(self, env: CorrectorEnv, config: RenderCompareConfig | None = None) -> None:
        if env.renderer is None:
            raise ValueError("render-compare needs a renderer")
        self.env = env
        self.config = config or RenderCompareConfig()
        if "compare" in env.options:
            self.config = replace(self.config, compare=env.options["compare"])
        compare = self.config.compare
        self.sprites = SpriteCache(env.renderer, env.catalog, lambda c: features(c, compare))

    def correct(self, view: StepView) -> list[Decision]:
        cam = view.camera
        catalog = view.shape.catalog
        compare = self.config.compare
        manual = features(view.manual_image, compare, paper_of(view.manual_image))
        poses = [p.pose for p in view.parts]
        keys = [(p.part_id, p.color, y) for p in view.parts for y in range(4)]
        self.sprites.prefetch(cam, keys)
        before = self.env.renderer.render(
            scene_items(view.shape.placements, catalog), cam, color=True, masks=False, depth=True
        )
        rest = features(before.color, compare)
        frame = Frame(manual, rest, before.depth.astype(np.float32))
        # the poses each part was last kept under: the same poses give the same answer again
        kept: list[list[Pose] | None] = [None] * len(poses)
        for _ in range(self.config.passes):
            moved = False
            for i, part in enumerate(view.parts):
                if kept[i] == poses:
                    continue
                others = [j for j in range(len(poses)) if j != i]
                placed = [
                    self.sprites.place(cam, self._key(view, j, poses[j]), poses[j]) for j in others
                ]
                shape = view.shape.copy()
                for j in others:
                    shape.add(
                        Placement(view.parts[j].part_id, poses[j], view.parts[j].color), check=False
                    )
                with frame.rest(placed, self.config.depth_tol):
                    best = self._best(view, i, poses[i], shape, frame)
                if best is not None and not _same(catalog, part.part_id, best, poses[i]):
                    poses[i] = best
                    moved = True
                else:
                    kept[i] = list(poses)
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
        self, view: StepView, i: int, current: Pose, shape: Assembly, frame: Frame
    ) -> Pose | None:
        """The alternative that beats the current pose by the margin, else None."""
        scored = self.scored(view, i, current, shape, frame)
        return None if scored is None else self.decide(scored, shape, view.parts[i].part_id)

    def scored(
        self,
        view: StepView,
        i: int,
        current: Pose,
        shape: Assembly,
        frame: Frame,
        cands: np.ndarray | None = None,
    ) -> Scored | None:
        """Part i's candidates (default: :meth:`_candidates`), their cheap scores, and the
        finalists' and the current pose's exact dE; None when there is no candidate."""
        cfg = self.config
        cam = view.camera
        part_id, color = view.parts[i].part_id, view.parts[i].color
        part = shape.catalog[part_id]
        if cands is None:
            cands = self._candidates(shape, part, current)
        if not len(cands):
            return None
        rough = np.full(len(cands), np.inf, np.float32)
        for yaw in part.distinct_yaws:
            sel = np.flatnonzero(cands[:, 3] == yaw)
            if len(sel):
                rough[sel] = self._rough(view, (part_id, color, yaw), cands[sel], frame)
        order = np.argsort(rough, kind="stable")[: cfg.finalists]
        deltas: dict[tuple, float] = {}  # poses that paste the same pixels score the same
        errors: dict[tuple, tuple[np.ndarray, np.ndarray, float] | None] = {}

        def delta(pose: Pose) -> tuple[float, Placed]:
            placed = self.sprites.place(cam, (part_id, color, pose.yaw), pose)
            at = (id(placed.sprite), placed.top, placed.left, placed.depth_shift)
            if at not in deltas:
                errors[at] = got = visible_errors(placed, frame, cfg.depth_tol)
                deltas[at] = _delta(placed, got)
            return deltas[at], placed

        finals = []
        for idx in order:
            pose = Pose.from_half(*(int(v) for v in cands[idx]))
            finals.append((delta(pose)[0], pose))
        here, placed = delta(current)
        need = cfg.margin * cfg.margin_unit * max(placed.sprite.size, 1)
        return Scored(cands, rough, order, finals, here, need, placed, errors)

    def decide(self, scored: Scored, shape: Assembly, part_id: str) -> Pose | None:
        """render-compare's rule on scored finalists: the best *valid* one if it beats the
        current pose by the margin. A *loose* one (it overlaps nothing but does not lock onto
        the predicted shape, typically because the part it sits on was misplaced in an
        earlier step) is taken only if it beats the best valid one by a second margin."""
        cfg = self.config
        here, need = scored.here, scored.need
        valid = loose = None
        for score, pose in sorted(scored.finals, key=lambda s: (s[0], s[1])):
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
        poses = _unique_rows(np.concatenate(rows).astype(np.int64))
        return poses[poses[:, 1] >= 0]

    def _rough(
        self,
        view: StepView,
        key: tuple[str, int, int],
        rows: np.ndarray,
        frame: Frame,
        samples: int | None = None,
    ) -> np.ndarray:
        """Cheap dE of many candidates of one yaw: a pixel subsample (``samples`` pixels,
        default ``sample_points``), occlusion ignored; one score per distinct pixel offset."""
        sprite = self.sprites.get(view.camera, key)
        if not sprite.size:
            return np.zeros(len(rows), np.float32)
        step = max(1, sprite.size // (samples or self.config.sample_points))
        ys, xs = (v[::step] for v in sprite.pixels)
        colors = sprite.color[ys, xs]  # (P, 3)
        px, _ = self.sprites.project(rows[:, :3] * np.array([10.0, 8.0, 10.0]))
        tops = np.rint(px[:, 1] - sprite.origin[1]).astype(np.int64)
        lefts = np.rint(px[:, 0] - sprite.origin[0]).astype(np.int64)
        h, w = frame.depth.shape
        offsets, back = np.unique((tops << 32) + (lefts + (1 << 31)), return_inverse=True)
        tops, lefts = offsets >> 32, (offsets & 0xFFFFFFFF) - (1 << 31)
        # offsets whose whole sample lies in the image need no clipping (most of them)
        whole = (
            (tops + ys.min() >= 0)
            & (tops + ys.max() < h)
            & (lefts + xs.min() >= 0)
            & (lefts + xs.max() < w)
        )
        sums = np.empty(len(offsets), np.float32)
        chunk = CHUNK * max(1, self.config.sample_points // len(ys))  # small samples: more rows
        for cut, idx in ((False, np.flatnonzero(whole)), (True, np.flatnonzero(~whole))):
            for lo in range(0, len(idx), chunk):
                at = idx[lo : lo + chunk]
                t, lf = tops[at], lefts[at]
                if not cut:
                    sums[at] = frame.gains((t * w + lf)[:, None] + (ys * w + xs)[None, :], colors)
                    continue
                rr, cc = t[:, None] + ys[None, :], lf[:, None] + xs[None, :]
                inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                flat = np.clip(rr, 0, h - 1) * w + np.clip(cc, 0, w - 1)
                sums[at] = np.where(inside, frame.gains(flat, colors, False), BIG).sum(axis=1)
        return (sums * step)[back.ravel()]


def _unique_rows(rows: np.ndarray) -> np.ndarray:
    """``np.unique(rows, axis=0)`` of int (hx, y, hz, yaw) rows, as int32 and in the same
    (lexicographic) order, by packing each row into one int64: 20 bits a coordinate, 2 for
    the yaw."""
    lo = int(rows[:, :3].min(initial=0))
    span = int(rows[:, :3].max(initial=0)) - lo
    if span >= 1 << BITS or not np.all((rows[:, 3] >= 0) & (rows[:, 3] < 4)):
        return np.unique(rows.astype(np.int32), axis=0)
    c = rows[:, :3] - lo
    keys = np.unique((((c[:, 0] << BITS | c[:, 1]) << BITS | c[:, 2]) << 2) | rows[:, 3])
    mask = (1 << BITS) - 1
    out = np.column_stack(
        [
            (keys >> (2 * BITS + 2)) + lo,
            (keys >> (BITS + 2) & mask) + lo,
            (keys >> 2 & mask) + lo,
            keys & 3,
        ]
    )
    return out.astype(np.int32)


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


class Frame:
    """The images one step is scored against: the manual, and the render of the rest.

    The rest starts as the render of the predicted shape before the step; ``rest`` pastes
    the step's other parts into it for the time one part is scored and then restores it,
    touching only the pixels the pasted parts can cover. ``error`` holds per pixel the rest's
    squared error to the manual, ``depth`` the rest's eye depth (0: nothing there). The
    manual is also kept as one flat array per channel, for fast gathers."""

    def __init__(self, manual: np.ndarray, color: np.ndarray, depth: np.ndarray) -> None:
        self.manual = manual
        self.color = color
        self.depth = depth
        self.error = _error(color, manual)
        self.planes = [np.ascontiguousarray(manual[..., c]).ravel() for c in range(3)]

    def gains(self, at: np.ndarray, colors: np.ndarray, less_rest: bool = True) -> np.ndarray:
        """Squared error of `colors` (P, 3) at flat pixels `at` (N, P), less the rest's error
        there (summed over P when `less_rest`, else per pixel)."""
        d = self.planes[0][at] - colors[:, 0]
        own = d * d
        for c in (1, 2):
            d = self.planes[c][at] - colors[:, c]
            d *= d
            own += d
        own -= self.error.reshape(-1)[at]
        return own.sum(axis=1) if less_rest else own

    @contextmanager
    def rest(self, placed: list[Placed], tol: float) -> Iterator[None]:
        """Within the block, the rest includes the `placed` sprites (pasted in order)."""
        wins = [w for w in (_window(p, self.depth.shape) for p in placed) if w is not None]
        if not wins:
            yield
            return
        r0 = min(w[0][0].start for w in wins)
        r1 = max(w[0][0].stop for w in wins)
        c0 = min(w[0][1].start for w in wins)
        c1 = max(w[0][1].stop for w in wins)
        box = np.s_[r0:r1, c0:c1]
        saved = self.color[box].copy(), self.depth[box].copy(), self.error[box].copy()
        try:
            for p in placed:
                _paste(self.color, self.depth, p, tol)
            self.error[box] = _error(self.color[box], self.manual[box])
            yield
        finally:
            self.color[box], self.depth[box], self.error[box] = saved


def _error(color: np.ndarray, manual: np.ndarray) -> np.ndarray:
    """Squared RGB error per pixel, summed over the channels in order (as ``np.sum`` does)."""
    d = color[..., 0] - manual[..., 0]
    out = d * d
    for c in (1, 2):
        d = color[..., c] - manual[..., c]
        d *= d
        out += d
    return out


def _paste(color: np.ndarray, depth: np.ndarray, placed: Placed, tol: float) -> None:
    """Draw a sprite into a colour/depth pair with the depth test (in place)."""
    win = _window(placed, depth.shape)
    if win is None:
        return
    img, spr = win
    vis = _visible(placed, spr, depth[img], tol)
    color[img][vis] = placed.sprite.color[spr][vis]
    depth[img][vis] = (placed.sprite.depth[spr] + np.float32(placed.depth_shift))[vis]


def _delta(placed: Placed, got: tuple[np.ndarray, np.ndarray, float] | None) -> float:
    """Exact dE of one pasted sprite from its :func:`visible_errors` (module docstring);
    pixels off the image cost BIG."""
    if got is None:
        return float(placed.sprite.size) * float(BIG)
    own, rest, off = got
    score = float(own.sum() - rest.sum())
    return score + off * float(BIG) if off else score


def visible_errors(
    placed: Placed, frame: Frame, tol: float
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Per visible pixel of a pasted sprite, its own squared error to the manual and the
    rest's there, and how many of its pixels fall off the image (None: all of them).

    A sprite wholly in the image is scored on its own pixels (gathered); one cut by the
    image's border on its clipped box. Both visit the same pixels in the same order."""
    s = placed.sprite
    (h, w), (hi, wi) = s.mask.shape, frame.depth.shape
    if placed.top >= 0 and placed.left >= 0 and placed.top + h <= hi and placed.left + w <= wi:
        ys, xs = s.pixels
        at = (ys + placed.top) * wi + (xs + placed.left)
        behind = frame.depth.reshape(-1)[at]
        d = s.pixel_depth + np.float32(placed.depth_shift)
        vis = (behind == 0) | (d < behind + tol)
        at = at[vis]
        own = _error(s.pixel_color[vis], frame.manual.reshape(-1, 3)[at])
        return own, frame.error.reshape(-1)[at], 0.0
    win = _window(placed, frame.depth.shape)
    if win is None:
        return None
    img, spr = win
    vis = _visible(placed, spr, frame.depth[img], tol)
    own = np.sum((s.color[spr][vis] - frame.manual[img][vis]) ** 2, axis=-1)
    return own, frame.error[img][vis], float(s.size) - float(s.mask[spr].sum())

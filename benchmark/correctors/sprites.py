"""Rendered parts as reusable image patches ("sprites"), for fast render-and-compare.

The manual camera is orthographic, so moving a part by a lattice step only shifts its image
(by the projection of the step) and its depth (by a constant). A part rendered once per
(type, colour, yaw) can therefore be pasted at any candidate pose, to the nearest pixel,
instead of being rendered again. Sprites are packed side by side into as few renders as
possible (they never overlap in the image, so none hides another), and kept per camera.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from legoeca.assembly import Pose
from legoeca.camera import Camera
from legoeca.colors import rgb
from legoeca.parts import Catalog

__all__ = ["Placed"]  # the public part (docs/reference/public-api.md)

PAD = 3  # pixels kept free around each sprite (edge lines, rounding)

SpriteKey = tuple[str, int, int]  # (part id, LDraw colour, yaw)


@dataclass(frozen=True)
class Sprite:
    """One part drawn alone: mask, shaded colour (0..255 float) and eye depth (LDU) of its
    pixels, and where its origin projects, in the patch's own pixel coordinates; ``pixels``
    (rows, cols of the mask, row-major) and ``size`` (their count) are kept for scoring."""

    mask: np.ndarray
    color: np.ndarray
    depth: np.ndarray
    origin: tuple[float, float]  # (col, row)
    origin_depth: float
    pixels: tuple[np.ndarray, np.ndarray]
    size: int
    pixel_color: np.ndarray  # (size, 3)
    pixel_depth: np.ndarray  # (size,)


@dataclass(frozen=True)
class Projector:
    """`Camera.project` as one affine map (world LDU -> col, row, depth), computed once."""

    a: np.ndarray  # (3, 3)
    b: np.ndarray  # (3,)

    @classmethod
    def of(cls, camera: Camera) -> Projector:
        pts = np.vstack([np.zeros(3), np.eye(3)])
        px, depth = camera.project(pts)
        out = np.column_stack([px, depth])  # (4, 3)
        return cls((out[1:] - out[0]).T.copy(), out[0].copy())

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) as (col, row) and eye depth (N,) of world points (N, 3)."""
        out = np.asarray(points, dtype=float).reshape(-1, 3) @ self.a.T + self.b
        return out[:, :2], out[:, 2]


@dataclass(frozen=True)
class Placed:
    """A sprite pasted at a pose: its top-left pixel in the image and the depth shift (LDU)."""

    sprite: Sprite
    top: int
    left: int
    depth_shift: float


class SpriteCache:
    """Sprites for one camera at a time (a new camera, i.e. a new manual, clears the cache)."""

    def __init__(
        self,
        renderer,
        catalog: Catalog,
        colors: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.renderer = renderer
        self.catalog = catalog
        #: what a sprite keeps of its rendered RGB pixels (default: them, as float32)
        self.colors = colors or (lambda rgb_: rgb_.astype(np.float32))
        self._camera: Camera | None = None
        self._sprites: dict[SpriteKey, Sprite] = {}
        self._aliases: dict[SpriteKey, Sprite] = {}  # any key -> its canonical key's sprite
        self.project: Projector | None = None

    def get(self, camera: Camera, key: SpriteKey) -> Sprite:
        """The sprite of (part id, colour, yaw) seen through `camera`."""
        if camera is not self._camera and camera != self._camera:
            self._reset(camera)
        sprite = self._aliases.get(key)
        if sprite is None:
            self.prefetch(camera, [key])
            sprite = self._aliases[key] = self._sprites[self._canonical(key)]
        return sprite

    def prefetch(self, camera: Camera, keys: list[SpriteKey]) -> None:
        """Render every missing sprite among `keys`, packed into as few renders as possible."""
        if camera != self._camera:
            self._reset(camera)
        missing = sorted({self._canonical(k) for k in keys} - set(self._sprites))
        if missing:
            self._render(camera, missing)

    def place(self, camera: Camera, key: SpriteKey, pose: Pose) -> Placed:
        """Where the sprite of `key` lands for a part at `pose`."""
        sprite = self.get(camera, key)
        px, depth = self.project(pose.translation_ldu())
        col, row, depth = float(px[0, 0]), float(px[0, 1]), float(depth[0])
        return Placed(
            sprite,
            int(round(row - sprite.origin[1])),
            int(round(col - sprite.origin[0])),
            depth - sprite.origin_depth,
        )

    def _reset(self, camera: Camera) -> None:
        self._camera, self._sprites, self._aliases = camera, {}, {}
        self.project = Projector.of(camera)

    def _canonical(self, key: SpriteKey) -> SpriteKey:
        """Yaws that give the same geometry share one sprite."""
        part = self.catalog[key[0]]
        yaw = min(y for y in range(4) if part.yaws_equivalent(y, key[2]))
        return (part.id, int(key[1]), yaw)

    def _extent(self, camera: Camera, key: SpriteKey) -> tuple[float, float, float, float]:
        """Pixel offsets (col0, row0, col1, row1) of the part's image around its origin."""
        part = self.catalog[key[0]]
        lo, hi = part.mesh.bounds
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        rot = Pose(0, 0, 0, key[2]).rotation()
        px, _ = camera.project(corners @ rot.T)
        o, _ = camera.project(np.zeros((1, 3)))
        d = px - o
        return (
            float(d[:, 0].min()),
            float(d[:, 1].min()),
            float(d[:, 0].max()),
            float(d[:, 1].max()),
        )

    def _render(self, camera: Camera, keys: list[SpriteKey]) -> None:
        """Shelf-pack the sprites into frames of the camera's size and render each frame."""
        from legoeca.render.renderer import RenderItem

        w_img, h_img = camera.width, camera.height
        boxes = []
        for key in keys:
            c0, r0, c1, r1 = self._extent(camera, key)
            w = min(math.ceil(c1 - c0) + 2 * PAD, w_img)
            h = min(math.ceil(r1 - r0) + 2 * PAD, h_img)
            boxes.append((key, c0, r0, w, h))
        boxes.sort(key=lambda b: (-b[4], b[0]))
        frames: list[list] = [[]]
        x = y = shelf = 0
        for key, c0, r0, w, h in boxes:
            if x + w > w_img:
                x, y, shelf = 0, y + shelf, 0
            if y + h > h_img:
                frames.append([])
                x = y = shelf = 0
            # the origin goes where the box's top-left lands at (left + PAD - c0, top + PAD - r0)
            frames[-1].append((key, y, x, w, h, x + PAD - c0, y + PAD - r0))
            x += w
            shelf = max(shelf, h)
        for frame in frames:
            if not frame:
                continue
            items, targets = [], []
            for key, _top, _left, _w, _h, oc, orow in frame:
                world = _pixel_to_world(camera, oc, orow)
                t = Pose(0, 0, 0, key[2]).transform()
                t[:3, 3] = world
                part = self.catalog[key[0]]
                items.append(RenderItem(part.mesh, t, rgb(key[1])))
                targets.append(world)
            res = self.renderer.render(items, camera, color=True, masks=True, depth=True)
            for j, (key, top, left, w, h, _oc, _orow) in enumerate(frame):
                px, depth = camera.project(targets[j][None, :])
                col, row = float(px[0, 0]), float(px[0, 1])
                sl = np.s_[top : top + h, left : left + w]
                mask = res.masks[sl] == j
                ys, xs = np.nonzero(mask)
                color = self.colors(res.color[sl])
                depth_px = np.where(mask, res.depth[sl], 0.0).astype(np.float32)
                self._sprites[key] = Sprite(
                    mask=mask,
                    color=color,
                    depth=depth_px,
                    origin=(col - left, row - top),
                    origin_depth=float(depth[0]),
                    pixels=(ys, xs),
                    size=len(ys),
                    pixel_color=color[ys, xs],
                    pixel_depth=depth_px[ys, xs],
                )


def _pixel_to_world(camera: Camera, col: float, row: float) -> np.ndarray:
    """The point in the plane through the camera target that projects to pixel (col, row)."""
    pose = camera.pose()
    right, up = pose[:3, 0], pose[:3, 1]
    lpp = camera.ldu_per_pixel
    target = np.asarray(camera.target, dtype=float)
    return target + lpp * ((col - camera.width / 2) * right - (row - camera.height / 2) * up)

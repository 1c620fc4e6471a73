"""Offscreen renderer for manual-style images, depth and exact per-part instance masks.

One `pyrender.OffscreenRenderer` and one persistent `pyrender.Scene` live as long as the
`Renderer`; part meshes are uploaded once per trimesh object and reused. Each frame is a single
segmentation pass with our shaders (`glsl`: id colour + lighting term, depth test on), from
which `shading` derives the masks, the depth and the lit, outlined colour image.
Part crops are drawn at their own size, in crop-sized companion renderers (`render_part`).
"""

from __future__ import annotations

import weakref
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from PIL import Image

from legoeca.camera import Camera
from legoeca.render import draw, glsl, shading, styles
from legoeca.render.backend import select_backend
from legoeca.render.fixes import import_pyrender

CROP_MARGIN = 0.08  # fraction of the part's extent kept free around it in `render_part` crops
CROP_SUPERSAMPLE = 2  # a crop whose square is wider than the crop is drawn this much larger
_DEPTH_PAD = 1.0  # LDU kept free in front of / behind the scene's depth range
REMEMBERED = 3  # scenes drawn with `reuse=True` that a renderer keeps (see `Renderer.render`)


@dataclass(eq=False)
class RenderItem:
    """One part to draw: a trimesh in LDU, its 4x4 pose in LDU, its RGB colour in 0..1."""

    mesh: trimesh.Trimesh
    transform: np.ndarray
    color: tuple[float, float, float]


@dataclass(eq=False)
class RenderResult:
    """What a render produced; fields that were not asked for are None.

    color: (H, W, 3) uint8 manual-style image; depth: (H, W) float32 eye distance in LDU, 0 on
    background; masks: (H, W) int16, index of the item in the input list, -1 on background.
    """

    color: np.ndarray | None = None
    depth: np.ndarray | None = None
    masks: np.ndarray | None = None


@dataclass(eq=False)
class _Uploaded:
    """A trimesh converted to pyrender once, with one scene node per simultaneous use."""

    ref: weakref.ref
    mesh: Any  # pyrender.Mesh
    corners: np.ndarray  # (8, 3) local bounding-box corners, for the depth range
    nodes: list = field(default_factory=list)


class Renderer:
    """Reusable offscreen renderer of `RenderItem` lists seen through a `Camera`.

    Not thread-safe; use one per process (joblib/loky workers each make their own). Meshes are
    cached by object identity: do not modify a trimesh in place after rendering it.
    """

    def __init__(self, width: int = 512, height: int = 512, backend: str | None = None) -> None:
        self.backend = select_backend(backend)
        self._pr = import_pyrender(self.backend)
        self.width, self.height = int(width), int(height)
        self._offscreen = self._pr.OffscreenRenderer(self.width, self.height)
        self._programs = glsl.install(self._offscreen, shading.LIGHT)
        draw.install(self._offscreen)
        self._scene = self._pr.Scene(bg_color=(0.0, 0.0, 0.0, 1.0))
        self._camera = self._pr.OrthographicCamera(xmag=1.0, ymag=1.0, znear=1.0, zfar=2.0)
        self._camera_node = self._scene.add(self._camera)
        self._uploaded: dict[int, _Uploaded] = {}
        # (scene key, the items' meshes, full result) of the last scenes drawn with reuse=True;
        # the meshes are held so that no key's mesh id can be reused by another mesh
        self._remembered: deque[tuple[tuple, list, RenderResult]] = deque(maxlen=REMEMBERED)
        self._companions: dict[int, Renderer] = {}  # crop-sized renderers (`_sized`)
        self._papers: dict[tuple[int, int, int], np.ndarray] = {}  # blank pages (`_paper`)

    # -- lifetime -------------------------------------------------------------------------------

    def close(self) -> None:
        """Free the GL context and every uploaded mesh; the renderer cannot be used afterwards."""
        for other in self._companions.values():
            other.close()
        self._companions.clear()
        if self._offscreen is not None:
            self._offscreen.delete()
            self._offscreen = None
        self._uploaded.clear()
        self._remembered.clear()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- rendering ------------------------------------------------------------------------------

    def render(
        self,
        items: Sequence[RenderItem],
        camera: Camera,
        *,
        color: bool = True,
        masks: bool = True,
        depth: bool = True,
        reuse: bool = False,
        style: styles.Style = styles.PLAIN,
    ) -> RenderResult:
        """Render `items` through `camera`; compute only the outputs that are asked for.

        `style`: how the colour image is drawn (`styles`); the masks and depth do not depend on
        it.

        `reuse`: if one of the last `REMEMBERED` scenes drawn with `reuse=True` had the same
        items (the same mesh objects, poses and colours, in order) and camera, answer with
        copies of its arrays instead of drawing again (the same bytes: a frame depends on
        nothing else); otherwise draw every output and remember them. The pipeline passes it
        where one scene is drawn twice: a step's manual image is the next step's shape before.
        """
        items = list(items)
        if reuse:
            key = (_scene_key(items, camera), style)
            for k, _, kept in self._remembered:
                if k == key:
                    return _copies(kept, color, masks, depth)
            full = self._draw(items, camera, True, True, True, style)
            self._remembered.append((key, [it.mesh for it in items], _copies(full)))
            return RenderResult(
                full.color if color else None,
                full.depth if depth else None,
                full.masks if masks else None,
            )
        return self._draw(items, camera, color, masks, depth, style)

    def _draw(
        self,
        items: list[RenderItem],
        camera: Camera,
        color: bool,
        masks: bool,
        depth: bool,
        style: styles.Style = styles.PLAIN,
    ) -> RenderResult:
        """One frame: stage the scene, one segmentation pass, the outputs asked for."""
        seg_map, znear, zfar = self._stage(items, camera)
        self._programs.light = style.light  # the lighting term of the style's colour image
        if not (color or masks or depth):
            return RenderResult()
        flags = self._pr.RenderFlags.SEG
        if not (color or masks):
            flags |= self._pr.RenderFlags.DEPTH_ONLY
            lin = self._offscreen.render(self._scene, flags, seg_map)
            return RenderResult(depth=shading.ortho_depth(lin, znear, zfar))
        seg, lin = self._offscreen.render(self._scene, flags, seg_map)
        ids = shading.decode_ids(seg, len(items))
        z = shading.ortho_depth(lin, znear, zfar) if depth else None
        result = RenderResult(depth=z, masks=ids if masks else None)
        if color:
            result.color = self._paper(style.paper)
            box = shading.item_box(ids)
            if box is not None:  # only the items' bounding box needs work
                z_box = shading.ortho_depth(lin[box], znear, zfar) if z is None else z[box]
                colors = np.array([it.color for it in items], np.float32).reshape(-1, 3)
                result.color[box] = styles.shade(
                    ids[box], seg[box][..., 2], z_box, colors, camera.ldu_per_pixel, style
                )
        return result

    def render_part(
        self,
        item: RenderItem,
        camera: Camera,
        crop: int | None = None,
        *,
        color: bool = True,
        masks: bool = False,
        depth: bool = False,
    ) -> RenderResult:
        """One part alone at its pose through `camera`, optionally as a square crop.

        With `crop`, the square `crop_square` gives is drawn directly at `crop` x `crop`
        pixels (the camera narrowed to it, `Camera.crop`); a square wider than `crop` frame
        pixels is drawn at CROP_SUPERSAMPLE times that and resized down (bilinear for colour,
        nearest for masks and depth), the antialiasing of a downscale (docs/reference/shards.md,
        "Part crops").
        """
        if crop is None:
            return self.render([item], camera, color=color, masks=masks, depth=depth)
        top, left, side = self.crop_square(item, camera)
        size = crop if side <= crop else CROP_SUPERSAMPLE * crop
        drawn = self._sized(size).render(
            [item], camera.crop(top, left, side, size), color=color, masks=masks, depth=depth
        )
        if size == crop:
            return drawn
        return RenderResult(
            color=None if drawn.color is None else shrink_color(drawn.color, crop),
            depth=None if drawn.depth is None else shrink_nearest(drawn.depth, crop),
            masks=None if drawn.masks is None else shrink_nearest(drawn.masks, crop),
        )

    def crop_square(self, item: RenderItem, camera: Camera) -> tuple[int, int, int]:
        """(top, left, side) in `camera`'s pixels of the square a `render_part` crop covers,
        computed from the part's projected vertices without drawing: centred on the part's
        projected box (clipped to the image), with CROP_MARGIN of its longer side free on
        each side plus a pixel; the whole image, centred, when the part is out of view. It
        is the square of the part's drawn pixels within a pixel (docs/reference/shards.md, "Part
        crops")."""
        t = np.asarray(item.transform, float)
        uv, _ = camera.project(np.asarray(item.mesh.vertices, float) @ t[:3, :3].T + t[:3, 3])
        size = np.array([camera.width, camera.height], float)
        lo = np.clip(uv.min(axis=0, initial=np.inf), 0.0, size)
        hi = np.clip(uv.max(axis=0, initial=-np.inf), 0.0, size)
        if not np.all(hi > lo):
            side = max(camera.width, camera.height)
            return (camera.height - side) // 2, (camera.width - side) // 2, side
        side = int(np.ceil(float(np.max(hi - lo)) * (1.0 + 2.0 * CROP_MARGIN))) + 2
        (col, row) = (lo + hi) / 2
        return int(round(row - side / 2)), int(round(col - side / 2)), side

    def _sized(self, size: int) -> Renderer:
        """This renderer's companion of `size` x `size` pixels (its own GL buffer, made on
        first use, closed with this one): what crops are drawn in."""
        if size == self.width == self.height:
            return self
        if self._offscreen is None:
            raise RuntimeError("Renderer is closed")
        other = self._companions.get(size)
        if other is None:
            other = self._companions[size] = Renderer(size, size, backend=self.backend)
        return other

    # -- internals ------------------------------------------------------------------------------

    def _paper(self, rgb: tuple[int, int, int]) -> np.ndarray:
        """A fresh blank frame of paper colour `rgb` (a copy of one kept per colour: a copy is
        much cheaper than `np.full`'s broadcast fill)."""
        page = self._papers.get(rgb)
        if page is None:
            page = self._papers[rgb] = np.full((self.height, self.width, 3), rgb, np.uint8)
        return page.copy()

    def _stage(
        self, items: list[RenderItem], camera: Camera
    ) -> tuple[dict[Any, np.ndarray], float, float]:
        """Pose one scene node per item and the camera; return the id colours and depth range."""
        if self._offscreen is None:
            raise RuntimeError("Renderer is closed")
        if (camera.width, camera.height) != (self.width, self.height):
            raise ValueError(
                f"camera is {camera.width}x{camera.height} but the renderer is "
                f"{self.width}x{self.height}"
            )
        if len(items) > shading.MAX_ITEMS:
            raise ValueError(f"at most {shading.MAX_ITEMS} items per render")
        self._drop_dead_meshes()
        used: dict[int, int] = {}
        seg_map: dict[Any, np.ndarray] = {}
        boxes, poses = [], []
        id_colors = shading.id_colors(len(items))
        for i, item in enumerate(items):
            entry = self._upload(item.mesh)
            if entry is None:
                continue
            k = used.get(id(entry), 0)
            used[id(entry)] = k + 1
            if k == len(entry.nodes):
                entry.nodes.append(self._scene.add(entry.mesh))
            node = entry.nodes[k]
            pose = np.asarray(item.transform, dtype=float)
            self._scene.set_pose(node, pose)
            seg_map[node] = id_colors[i]
            boxes.append(entry.corners)
            poses.append(pose)
        cam_pose = camera.pose()
        znear, zfar = _depth_range(boxes, poses, cam_pose, camera.distance)
        self._camera.xmag, self._camera.ymag = camera.xmag, camera.ymag
        self._camera.znear, self._camera.zfar = znear, zfar
        self._scene.set_pose(self._camera_node, cam_pose)
        return seg_map, znear, zfar

    def _upload(self, mesh: trimesh.Trimesh) -> _Uploaded | None:
        """The cached pyrender mesh for this trimesh object, converting it on first use."""
        entry = self._uploaded.get(id(mesh))
        if entry is not None and entry.ref() is mesh:
            return entry
        if entry is not None:  # a dead mesh's id was reused
            self._forget(id(mesh))
        if len(mesh.faces) == 0:
            return None
        primitive = self._pr.Primitive(
            positions=np.asarray(mesh.vertices, np.float32),
            indices=np.asarray(mesh.faces, np.uint32),
            mode=self._pr.constants.GLTF.TRIANGLES,
        )
        lo, hi = np.asarray(mesh.bounds, float)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        entry = _Uploaded(weakref.ref(mesh), self._pr.Mesh(primitives=[primitive]), corners)
        self._uploaded[id(mesh)] = entry
        return entry

    def _forget(self, key: int) -> None:
        """Remove a cached mesh's nodes; pyrender frees its GL buffers on the next render."""
        for node in self._uploaded.pop(key).nodes:
            self._scene.remove_node(node)

    def _drop_dead_meshes(self) -> None:
        """Forget meshes whose trimesh has been garbage-collected."""
        for key in [k for k, e in self._uploaded.items() if e.ref() is None]:
            self._forget(key)


def _scene_key(items: list[RenderItem], camera: Camera) -> tuple:
    """What a frame depends on: the camera and each item's mesh identity, pose and colour."""
    return (
        camera,
        tuple(
            (id(it.mesh), np.asarray(it.transform, float).tobytes(), tuple(it.color))
            for it in items
        ),
    )


def _copies(
    result: RenderResult, color: bool = True, masks: bool = True, depth: bool = True
) -> RenderResult:
    """Copies of the asked-for arrays of a result (None where not asked or not there)."""

    def copy(a: np.ndarray | None, want: bool) -> np.ndarray | None:
        return None if a is None or not want else a.copy()

    return RenderResult(
        copy(result.color, color), copy(result.depth, depth), copy(result.masks, masks)
    )


def _depth_range(
    boxes: list[np.ndarray], poses: list[np.ndarray], cam_pose: np.ndarray, distance: float
) -> tuple[float, float]:
    """znear/zfar that just cover the items' bounding boxes (tight range = precise depth)."""
    if not boxes:
        return max(distance - 1.0, 1.0), distance + 1.0
    back, eye = cam_pose[:3, 2], cam_pose[:3, 3]
    poses_ = np.stack(poses)
    # Eye distance of p = R c + t along the view direction: (eye - p) . back.
    along = np.einsum("nkj,nij,i->nk", np.stack(boxes), poses_[:, :3, :3], back)
    d = (eye @ back - poses_[:, :3, 3] @ back)[:, None] - along
    pad = _DEPTH_PAD + 0.01 * float(d.max() - d.min())
    znear = max(float(d.min()) - pad, 1.0)
    return znear, max(float(d.max()) + pad, znear + 1.0)


def shrink_color(img: np.ndarray, size: int) -> np.ndarray:
    """A square colour image resized (bilinear, antialiased) to `size` x `size`."""
    return np.asarray(Image.fromarray(img).resize((size, size), Image.Resampling.BILINEAR))


def shrink_nearest(img: np.ndarray, size: int) -> np.ndarray:
    """A square image resized by nearest-neighbour sampling (for ids and depth)."""
    idx = ((np.arange(size) + 0.5) * (img.shape[0] / size)).astype(np.intp)
    return img[idx][:, idx]

"""Numpy post-processing of one segmentation pass: ids, depth, manual-style shading and lines.

The renderer draws every item once in a flat id colour (exact masks, no lighting). Everything
else comes from that id image and the depth image: surface normals from depth differences
(orthographic, so exact on flat faces), directional + ambient shading, and dark lines where the
instance changes, the depth jumps or the surface bends, as in a printed instruction booklet.
"""

from __future__ import annotations

import numpy as np

from legoeca.camera import Camera

AMBIENT = 0.5
DIFFUSE = 0.5
# Light direction in a camera-yawed world frame (up, camera-right, towards the camera): from
# above, a little from the viewer's left, so top > left side > right side in brightness.
LIGHT_UP, LIGHT_RIGHT, LIGHT_BACK = 1.0, -0.3, 0.45
LINE_GREY = 0.12  # line colour on ordinary parts
LINE_GREY_ON_DARK = 0.45  # line colour on parts darker than DARK_LUMA
DARK_LUMA = 0.2
CREASE_PIXELS = 0.4  # depth-slope change (pixel widths per pixel) that draws a crease line
JUMP_PIXELS = 2.5  # depth change to a neighbour (pixel widths) that makes a step, not a crease
MAX_ITEMS = 32766  # ids fit int16 masks (-1 = background)


def id_colors(n: int) -> np.ndarray:
    """(n, 3) segmentation colours in 0..255 that encode item i as the 24-bit number i + 1."""
    k = np.arange(1, n + 1)
    return np.stack([(k >> 16) & 255, (k >> 8) & 255, k & 255], axis=1).astype(float)


def decode_ids(seg: np.ndarray, n: int) -> np.ndarray:
    """(H, W, 3) uint8 segmentation image -> (H, W) int16 item ids, -1 for background."""
    if n < 255:
        ids = seg[..., 2].astype(np.int16)
    else:
        ids = (
            (seg[..., 0].astype(np.int32) << 16)
            | (seg[..., 1].astype(np.int32) << 8)
            | seg[..., 2].astype(np.int32)
        ).astype(np.int16)
    ids -= 1
    return ids


def ortho_depth(lin: np.ndarray, znear: float, zfar: float) -> np.ndarray:
    """Undo pyrender's perspective depth linearisation, which it applies to ortho cameras too.

    pyrender returns 2nf / (f + n - x (f - n)) for NDC depth x; for an orthographic camera the
    true eye distance is n + (x + 1)(f - n) / 2, which simplifies to f + n - nf / lin.
    Background (0) stays 0.
    """
    n, f = float(znear), float(zfar)
    q = np.divide(n * f, lin, out=np.full(lin.shape, f + n, np.float32), where=lin > 0)
    return np.subtract(np.float32(f + n), q, dtype=np.float32)


_FAR = np.float32(1e30)  # depth given to background pixels, and "no same-item neighbour"
_HUGE = np.float32(1e29)  # differences beyond this involve a missing neighbour


def _cut(a: np.ndarray, axis: int, start: int, stop: int | None) -> np.ndarray:
    """a[start:stop] along `axis` (0 or 1), as a view."""
    return a[:, start:stop] if axis == 1 else a[start:stop]


def _slope_and_lines(
    ids: np.ndarray, far: np.ndarray, s: np.float32, axis: int, edge: np.ndarray
) -> np.ndarray:
    """Per-pixel depth slope along `axis`; ORs instance, crease and depth-step lines into `edge`.

    `far` is the depth with background at _FAR. A pixel's slope is the gentler of its two
    one-sided differences inside its own item, so pixels next to an edge keep the slope of their
    own face (0 if it has no such neighbour). In an orthographic view a crease between two faces
    is exactly a change of the depth slope, so lines inside an item come from the second
    difference of depth: a moderate change is a crease (line on that pixel), a large one a step
    (line on the nearer side only, where the second difference is positive).
    """
    id1, id2 = _cut(ids, axis, 0, -1), _cut(ids, axis, 1, None)
    z1, z2 = _cut(far, axis, 0, -1), _cut(far, axis, 1, None)
    same = id1 == id2
    # q[k + 1] = difference of pair k (pixels k, k + 1) within one item, else _FAR; q[0] and
    # q[-1] are _FAR. For pixel j, q[j + 1] is the forward and q[j] the backward difference.
    shape = list(ids.shape)
    shape[axis] += 1
    q = np.full(shape, _FAR, np.float32)
    np.subtract(z2, z1, out=_cut(q, axis, 1, -1), where=same)
    aq = np.abs(q)
    fwd, bwd = _cut(q, axis, 1, None), _cut(q, axis, 0, -1)
    afwd, abwd = _cut(aq, axis, 1, None), _cut(aq, axis, 0, -1)
    slope = np.where(afwd <= abwd, fwd, bwd)
    slope[slope >= _HUGE] = 0.0
    second = fwd - bwd
    bend = np.abs(second)
    line = (bend > CREASE_PIXELS * s) & (bend < _HUGE)
    line &= (np.maximum(afwd, abwd) <= JUMP_PIXELS * s) | (second > 0)
    edge |= line
    # Instance change: the line goes on the nearer pixel (background is _FAR away).
    other = ~same
    near1 = z1 <= z2
    _cut(edge, axis, 0, -1)[...] |= other & near1
    _cut(edge, axis, 1, None)[...] |= other & ~near1
    return slope


def shade(ids: np.ndarray, depth: np.ndarray, colors: np.ndarray, camera: Camera) -> np.ndarray:
    """Manual-style RGB uint8 image: shaded item colours on white with dark edge lines.

    `ids` (H, W) int16 with -1 background, `depth` (H, W) float32 eye distance (0 background),
    `colors` (n, 3) RGB in 0..1 per item. Only the bounding box of the items is processed.
    """
    out = np.full(ids.shape + (3,), 255, np.uint8)
    fg = ids >= 0
    rows, cols = np.flatnonzero(fg.any(axis=1)), np.flatnonzero(fg.any(axis=0))
    if rows.size == 0:
        return out
    box = np.s_[max(rows[0] - 1, 0) : rows[-1] + 2, max(cols[0] - 1, 0) : cols[-1] + 2]
    ids = ids[box]
    far = np.where(fg[box], depth[box], _FAR)
    s = np.float32(camera.ldu_per_pixel)
    edge = np.zeros(ids.shape, bool)
    gx = _slope_and_lines(ids, far, s, 1, edge)
    gy = _slope_and_lines(ids, far, s, 0, edge)
    # Camera-space normal (x right, y up, z towards the eye) is (gx / s, -gy / s, 1), normalised.
    lx, ly, lz = camera_light(camera)
    ndl = gx * np.float32(lx / s)
    ndl -= gy * np.float32(ly / s)
    ndl += np.float32(lz)
    gx *= gx
    gy *= gy
    gx += gy
    gx *= 1.0 / (s * s)
    gx += 1.0
    np.sqrt(gx, out=gx)
    ndl /= gx
    out[box] = _compose(ids, ndl, edge, colors)
    return out


def camera_light(camera: Camera) -> tuple[float, float, float]:
    """The unit light direction in camera coordinates (x right, y up, z towards the eye).

    The light is fixed relative to the camera's yaw, so every view gets the same look; in camera
    coordinates it then depends on the elevation only.
    """
    el = np.radians(camera.elevation)
    lx = LIGHT_RIGHT
    ly = LIGHT_UP * np.cos(el) - LIGHT_BACK * np.sin(el)
    lz = LIGHT_UP * np.sin(el) + LIGHT_BACK * np.cos(el)
    norm = float(np.sqrt(lx * lx + ly * ly + lz * lz))
    return lx / norm, float(ly) / norm, float(lz) / norm


_LEVELS = 256  # shading levels per item colour in the lookup table; one more for the line


def _compose(ids: np.ndarray, ndl: np.ndarray, edge: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """One table lookup per pixel: (item, shading level or line) -> RGB uint8 (white for bg)."""
    colors = np.asarray(colors, np.float32).reshape(-1, 3)
    levels = AMBIENT + DIFFUSE * np.linspace(0.0, 1.0, _LEVELS, dtype=np.float32)
    luma = colors @ np.array([0.299, 0.587, 0.114], np.float32)
    line = np.where(luma < DARK_LUMA, LINE_GREY_ON_DARK, LINE_GREY).astype(np.float32)
    table = np.empty((len(colors) + 1, _LEVELS + 1, 3), np.float32)
    table[0] = 1.0  # background
    table[1:, :_LEVELS] = colors[:, None, :] * levels[None, :, None]
    table[1:, _LEVELS] = line[:, None]
    table = (table * 255.0 + 0.5).astype(np.uint8).reshape(-1, 3)
    np.clip(ndl, 0.0, 1.0, out=ndl)
    ndl *= _LEVELS - 1
    index = ndl.astype(np.int32)  # truncation: a level in [0, _LEVELS - 1]
    np.maximum(index, edge * np.int32(_LEVELS), out=index)  # level _LEVELS is the line colour
    index += ids * np.int32(_LEVELS + 1) + np.int32(_LEVELS + 1)
    return np.take(table, index, axis=0)

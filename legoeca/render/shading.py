"""Numpy post-processing of the renderer's one GL pass into masks, depth and the manual image.

The pass (see `glsl`) writes per pixel the item id (red, green) and the face's lighting term
n . l (blue), plus depth. Here: ids -> int16 masks, pyrender's depth -> true orthographic depth,
and the manual-style image: each item's colour times ambient + diffuse lighting, on white, with
dark lines where the item changes (on the nearer side), where the lighting jumps inside an item
(a crease between faces) and where the depth jumps inside an item (a part hiding its own back).
"""

from __future__ import annotations

import numpy as np

AMBIENT = 0.5
DIFFUSE = 0.5
# Light direction as weights on world up and the camera's horizontal right and back (towards the
# eye) axes: from above, a little from the viewer's left, so top > left side > right side.
LIGHT = (1.0, -0.3, 0.45)
LINE_GREY = 0.12  # line colour on ordinary parts
LINE_GREY_ON_DARK = 0.45  # line colour on parts darker than DARK_LUMA
DARK_LUMA = 0.2
CREASE_LEVELS = 32  # n . l change (in 1/255) between neighbours of one item that draws a line
JUMP_PIXELS = 2.5  # depth change (in pixel widths) between neighbours of one item: a line
MAX_ITEMS = 32766  # ids fit int16 masks (-1 = background) and the 16-bit id colour


def id_colors(n: int) -> np.ndarray:
    """(n, 3) segmentation colours in 0..255: item i as the 16-bit number i + 1 in red, green."""
    k = np.arange(1, n + 1)
    return np.stack([(k >> 8) & 255, k & 255, np.zeros_like(k)], axis=1).astype(float)


def decode_ids(seg: np.ndarray, n: int) -> np.ndarray:
    """(H, W, 3) uint8 pass image -> (H, W) int16 item ids, -1 for background."""
    ids = seg[..., 1].astype(np.int16)
    if n >= 255:
        ids |= seg[..., 0].astype(np.int16) << 8
    ids -= 1
    return ids


def ortho_depth(lin: np.ndarray, znear: float, zfar: float) -> np.ndarray:
    """Undo pyrender's perspective depth linearisation, which it applies to ortho cameras too.

    pyrender returns 2nf / (f + n - x (f - n)) for NDC depth x; for an orthographic camera the
    true eye distance is n + (x + 1)(f - n) / 2, which simplifies to f + n - nf / lin.
    Background (0) stays 0.
    """
    n, f = float(znear), float(zfar)
    with np.errstate(divide="ignore"):  # background: -inf, clipped to 0 below
        z = np.divide(np.float32(-n * f), lin, dtype=np.float32)
    z += np.float32(f + n)
    return np.maximum(z, 0.0, out=z)


_FAR = np.float32(1e30)  # depth given to background pixels


def _mark_lines(
    ids: np.ndarray, level: np.ndarray, far: np.ndarray, jump: float, axis: int, edge: np.ndarray
) -> None:
    """OR into `edge` the lines between neighbours along `axis`, each on the nearer pixel."""

    def pair(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (a[:, :-1], a[:, 1:]) if axis == 1 else (a[:-1], a[1:])

    (i1, i2), (l1, l2), (z1, z2) = pair(ids), pair(level), pair(far)
    change = i1 != i2
    change |= np.abs(z2 - z1) > jump  # also every item/background border: that is _FAR deep
    change |= np.abs(l2 - l1) > CREASE_LEVELS
    near1 = z1 <= z2
    e1, e2 = pair(edge)
    e1 |= change & near1
    e2 |= change & ~near1


def item_box(ids: np.ndarray) -> tuple[slice, slice] | None:
    """Slices of the items' bounding box plus a one-pixel border; None if nothing was drawn."""
    fg = ids >= 0
    rows, cols = np.flatnonzero(fg.any(axis=1)), np.flatnonzero(fg.any(axis=0))
    if rows.size == 0:
        return None
    return (
        slice(max(rows[0] - 1, 0), rows[-1] + 2),
        slice(max(cols[0] - 1, 0), cols[-1] + 2),
    )


def shade(
    ids: np.ndarray, level: np.ndarray, depth: np.ndarray, colors: np.ndarray, ldu_per_pixel: float
) -> np.ndarray:
    """Manual-style RGB uint8 image: lit item colours on white with dark lines.

    `ids` (H, W) int16 with -1 background, `level` (H, W) uint8 n . l in 1/255, `depth` (H, W)
    float32 eye distance, `colors` (n, 3) RGB in 0..1 per item. Any window of a frame works
    (lines need a pixel's neighbours, so give the items a one-pixel border: see `item_box`).
    """
    level = level.astype(np.int16)
    far = np.where(ids >= 0, depth, _FAR)
    edge = np.zeros(ids.shape, bool)
    jump = JUMP_PIXELS * float(ldu_per_pixel)
    _mark_lines(ids, level, far, jump, 1, edge)
    _mark_lines(ids, level, far, jump, 0, edge)
    return _compose(ids, level, edge, colors)


_LEVELS = 256  # shading levels per item colour in the lookup table; one more for the line


def _compose(
    ids: np.ndarray, level: np.ndarray, edge: np.ndarray, colors: np.ndarray
) -> np.ndarray:
    """One table lookup per pixel: (item, lighting level or line) -> RGB uint8 (white for bg)."""
    colors = np.asarray(colors, np.float32).reshape(-1, 3)
    light = AMBIENT + DIFFUSE * np.arange(_LEVELS, dtype=np.float32) / np.float32(_LEVELS - 1)
    luma = colors @ np.array([0.299, 0.587, 0.114], np.float32)
    line = np.where(luma < DARK_LUMA, LINE_GREY_ON_DARK, LINE_GREY).astype(np.float32)
    table = np.empty((len(colors) + 1, _LEVELS + 1, 3), np.float32)
    table[0] = 1.0  # background
    table[1:, :_LEVELS] = colors[:, None, :] * light[None, :, None]
    table[1:, _LEVELS] = line[:, None]
    table = (table * 255.0 + 0.5).astype(np.uint8).reshape(-1, 3)
    index = np.maximum(level, edge * np.int16(_LEVELS), dtype=np.int32)  # _LEVELS: line colour
    index += ids * np.int32(_LEVELS + 1) + np.int32(_LEVELS + 1)
    return np.take(table, index, axis=0)

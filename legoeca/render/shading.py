"""Numpy post-processing of one segmentation pass: ids, depth, manual-style shading and lines.

The renderer draws every item once in a flat id colour (exact masks, no lighting). Everything
else comes from that id image and the depth image: surface normals from depth differences
(orthographic, so exact on flat faces), directional + ambient shading, and dark lines where the
instance, the depth or the normal changes, as in a printed instruction booklet.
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
CREASE_COS = float(np.cos(np.radians(35.0)))  # a normal turning by more than this draws a line
JUMP_PIXELS = 2.0  # a depth step this many pixel-widths off the local slope draws a line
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


def _pairs(a: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Views of the first (left/upper) and second (right/lower) pixel of each neighbour pair."""
    return (a[:, :-1], a[:, 1:]) if axis == 1 else (a[:-1], a[1:])


def _mark(edge: np.ndarray, first: np.ndarray, second: np.ndarray, axis: int) -> None:
    """OR pair marks into the per-pixel edge mask."""
    e1, e2 = _pairs(edge, axis)
    e1 |= first
    e2 |= second


def _spread(
    pair_values: np.ndarray, shape: tuple[int, ...], axis: int
) -> tuple[np.ndarray, np.ndarray]:
    """Pair values as per-pixel forward and backward arrays (inf where there is no pair)."""
    fwd = np.full(shape, np.inf, np.float32)
    bwd = np.full(shape, np.inf, np.float32)
    f1, _ = _pairs(fwd, axis)
    _, b2 = _pairs(bwd, axis)
    f1[...] = pair_values
    b2[...] = pair_values
    return fwd, bwd


def _gentler(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise the value of smaller magnitude; 0 where both are inf (missing)."""
    g = np.where(np.abs(a) <= np.abs(b), a, b)
    g[np.isinf(g)] = 0.0
    return g


def _slopes_and_lines(
    ids: np.ndarray,
    depth: np.ndarray,
    far: np.ndarray,
    fg: np.ndarray,
    s: np.float32,
    axis: int,
    edge: np.ndarray,
) -> np.ndarray:
    """Per-pixel depth slope along `axis`; marks instance and depth-step lines into `edge`.

    The slope at a pixel is the gentler of its two one-sided differences within the same item,
    so pixels next to an edge still get the slope of their own face.
    """
    id1, id2 = _pairs(ids, axis)
    z1, z2 = _pairs(far, axis)
    dz1, dz2 = _pairs(depth, axis)
    same = (id1 == id2) & _pairs(fg, axis)[0]
    d = np.where(same, dz2 - dz1, np.float32(np.inf))
    # Instance change: the line goes on the nearer pixel (background is infinitely far).
    other = id1 != id2
    near1 = z1 <= z2
    # Depth step inside one item: a large difference unlike both neighbouring pairs (a crease
    # changes the slope once; a step is an outlier on both sides).
    prev, nxt = _neighbours(d, axis)
    big = JUMP_PIXELS * s
    step = same & (np.abs(d) > big) & (np.abs(d - prev) > big) & (np.abs(d - nxt) > big)
    away = d > 0
    _mark(edge, (other & near1) | (step & away), (other & ~near1) | (step & ~away), axis)
    fwd, bwd = _spread(d, ids.shape, axis)
    return _gentler(fwd, bwd)


def _neighbours(d: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """For each pair, the values of the previous and next pair along `axis` (inf at the ends)."""
    widths = [(0, 0), (1, 1)] if axis == 1 else [(1, 1), (0, 0)]
    padded = np.pad(d, widths, constant_values=np.inf)
    if axis == 1:
        return padded[:, :-2], padded[:, 2:]
    return padded[:-2], padded[2:]


def shade(ids: np.ndarray, depth: np.ndarray, colors: np.ndarray, camera: Camera) -> np.ndarray:
    """Manual-style RGB uint8 image: shaded item colours on white with dark edge lines.

    `ids` (H, W) int16 with -1 background, `depth` (H, W) float32 eye distance (0 background),
    `colors` (n, 3) RGB in 0..1 per item.
    """
    s = np.float32(camera.ldu_per_pixel)
    fg = ids >= 0
    far = np.where(fg, depth, np.float32(np.inf))
    edge = np.zeros(ids.shape, bool)
    gx = _slopes_and_lines(ids, depth, far, fg, s, 1, edge)
    gy = _slopes_and_lines(ids, depth, far, fg, s, 0, edge)
    # Camera-space normal of the depth surface (x right, y up, z towards the eye), unnormalised.
    nx, ny = gx / s, gy / -s
    inv_norm = 1.0 / np.sqrt(nx * nx + ny * ny + 1.0)
    light = _camera_light(camera)
    ndl = (nx * light[0] + ny * light[1] + light[2]) * inv_norm
    intensity = np.float32(AMBIENT) + np.float32(DIFFUSE) * np.maximum(ndl, 0.0)
    for axis in (1, 0):
        (x1, x2), (y1, y2), (w1, w2) = _pairs(nx, axis), _pairs(ny, axis), _pairs(inv_norm, axis)
        id1, id2 = _pairs(ids, axis)
        cos = (x1 * x2 + y1 * y2 + 1.0) * w1 * w2
        crease = (id1 == id2) & _pairs(fg, axis)[0] & (cos < CREASE_COS)
        _pairs(edge, axis)[0][...] |= crease
    return _compose(ids, intensity, edge, fg, colors)


def _camera_light(camera: Camera) -> np.ndarray:
    """The light direction in camera coordinates (unit vector towards the light)."""
    pose = camera.pose()
    right, back = pose[:3, 0].copy(), pose[:3, 2].copy()
    right[1] = back[1] = 0.0
    right /= max(np.linalg.norm(right), 1e-9)
    back /= max(np.linalg.norm(back), 1e-9)
    world = LIGHT_UP * np.array([0.0, 1.0, 0.0]) + LIGHT_RIGHT * right + LIGHT_BACK * back
    world /= np.linalg.norm(world)
    return (pose[:3, :3].T @ world).astype(np.float32)


def _compose(
    ids: np.ndarray, intensity: np.ndarray, edge: np.ndarray, fg: np.ndarray, colors: np.ndarray
) -> np.ndarray:
    """Palette lookup x intensity on white, then line colour on edge pixels, as uint8."""
    colors = np.asarray(colors, np.float32).reshape(-1, 3)
    luma = colors @ np.array([0.299, 0.587, 0.114], np.float32)
    lines = np.where(luma < DARK_LUMA, LINE_GREY_ON_DARK, LINE_GREY).astype(np.float32)
    palette = np.vstack([np.ones((1, 3), np.float32), colors])
    line_palette = np.concatenate([[1.0], lines]).astype(np.float32)
    index = ids.astype(np.intp) + 1
    value = np.where(fg, intensity, np.float32(1.0))
    img = palette[index] * value[..., None]
    img[edge] = line_palette[index[edge]][:, None]
    return (img * 255.0 + 0.5).astype(np.uint8)

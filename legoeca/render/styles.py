"""Drawing styles of the manual image: the renderer's one pass, composed another way.

A style changes only the colour image, never the masks or the depth: the light direction the
shader uses for its lighting term, how that term shades an item (smooth, or cel-shaded in flat
bands), how thick and dark the lines are at id and depth breaks (outlines) and at lighting
breaks inside an item (creases), a gain on the item colours (print variation) and the paper
colour. ``plain`` is the renderer's own look, byte for byte (`shading.shade`);
docs/reference/tracks.md ("style") describes ``booklet``, the benchmark's second style.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legoeca.errors import UserError
from legoeca.render import shading


@dataclass(frozen=True)
class Style:
    """How the colour image is composed from the pass (see the module docstring)."""

    name: str
    summary: str
    light: tuple[float, float, float] = shading.LIGHT  # (up, right, back) weights, as `glsl`
    ambient: float = shading.AMBIENT
    diffuse: float = shading.DIFFUSE
    bands: int = 0  # 0: smooth shading; n >= 2: n flat bands (cel shading)
    outline_px: int = 1  # width of the lines at id and depth breaks, inside the nearer item
    outline_grey: float = shading.LINE_GREY  # their grey on ordinary parts
    crease_grey: float = shading.LINE_GREY  # grey of the lines where the lighting jumps
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)  # gain on each item colour's R, G, B
    paper: tuple[int, int, int] = (255, 255, 255)  # background RGB

    def __post_init__(self) -> None:
        if self.bands == 1 or self.bands < 0 or self.outline_px < 1:
            raise ValueError(f"style {self.name}: bands 0 or >= 2, outline_px >= 1")


PLAIN = Style("plain", "the renderer's own look: smooth shading, thin lines, white paper")
STYLES = {
    s.name: s
    for s in (
        PLAIN,
        Style(
            "booklet",
            "instruction-booklet look: cel shading in 3 bands lit from the viewer's right, "
            "2-pixel near-black outlines, lighter creases, warm print tint on off-white paper",
            light=(1.0, 0.5, 0.3),
            ambient=0.6,
            diffuse=0.45,
            bands=3,
            outline_px=2,
            outline_grey=0.04,
            crease_grey=0.3,
            tint=(1.04, 0.99, 0.9),
            paper=(250, 246, 236),
        ),
    )
}


def get_style(name: str) -> Style:
    """The style called ``name``; a one-line UserError naming the known styles otherwise."""
    try:
        return STYLES[name]
    except KeyError:
        raise UserError(f"unknown style {name!r}; known styles: {', '.join(STYLES)}") from None


def shade(
    ids: np.ndarray,
    level: np.ndarray,
    depth: np.ndarray,
    colors: np.ndarray,
    ldu_per_pixel: float,
    style: Style = PLAIN,
) -> np.ndarray:
    """The colour image of a window of the pass in ``style`` (arguments as `shading.shade`,
    with ``level`` lit by ``style.light``); ``plain`` is `shading.shade` itself."""
    if style == PLAIN:
        return shading.shade(ids, level, depth, colors, ldu_per_pixel)
    level = level.astype(np.int16)
    far = np.where(ids >= 0, depth, shading._FAR)
    jump = shading.JUMP_PIXELS * float(ldu_per_pixel)
    outline = np.zeros(ids.shape, bool)
    lines = np.zeros(ids.shape, bool)
    flat = np.zeros_like(level)
    for axis in (1, 0):
        shading._mark_lines(ids, flat, far, jump, axis, outline)  # ids and depth only
        shading._mark_lines(ids, level, far, jump, axis, lines)  # and creases
    creases = lines & ~outline
    inside = ids >= 0
    for _ in range(style.outline_px - 1):  # thicken inwards: the silhouette stays the same
        grown = outline.copy()
        grown[1:] |= outline[:-1]
        grown[:-1] |= outline[1:]
        grown[:, 1:] |= outline[:, :-1]
        grown[:, :-1] |= outline[:, 1:]
        outline = grown & inside
    return _compose(ids, level, outline, creases & ~outline, colors, style)


_LEVELS = 256  # lighting levels per item in the lookup table, then the crease and outline


def _compose(
    ids: np.ndarray,
    level: np.ndarray,
    outline: np.ndarray,
    creases: np.ndarray,
    colors: np.ndarray,
    style: Style,
) -> np.ndarray:
    """One table lookup per pixel: (item, lighting level, crease or outline) -> RGB uint8."""
    colors = np.minimum(np.asarray(colors, np.float32).reshape(-1, 3) * style.tint, 1.0)
    term = np.arange(_LEVELS, dtype=np.float32) / np.float32(_LEVELS - 1)
    if style.bands:
        term = np.minimum(np.floor(term * style.bands), style.bands - 1) / (style.bands - 1)
    light = style.ambient + style.diffuse * term
    dark = colors @ np.array([0.299, 0.587, 0.114], np.float32) < shading.DARK_LUMA
    table = np.empty((len(colors) + 1, _LEVELS + 2, 3), np.float32)
    table[0] = np.asarray(style.paper, np.float32) / 255.0
    table[1:, :_LEVELS] = np.minimum(colors[:, None, :] * light[None, :, None], 1.0)
    table[1:, _LEVELS] = np.where(dark, shading.LINE_GREY_ON_DARK, style.crease_grey)[:, None]
    table[1:, _LEVELS + 1] = np.where(dark, shading.LINE_GREY_ON_DARK, style.outline_grey)[:, None]
    table = (table * 255.0 + 0.5).astype(np.uint8).reshape(-1, 3)
    index = level.astype(np.int32)
    index[creases] = _LEVELS
    index[outline] = _LEVELS + 1
    index += ids * np.int32(_LEVELS + 2) + np.int32(_LEVELS + 2)
    return np.take(table, index, axis=0)

"""What render-compare compares: raw RGB, or per-pixel features that a drawing style moves
little (docs/models/render-compare.md, "On the style track").

A manual drawn in another style than the corrector's renders (another paper, light, shading
and print tint) differs from them on every pixel, right pose or not, so raw RGB squared
error stops telling poses apart. The ``robust`` features keep what a style leaves alone: the
image is white-balanced so that its paper is white, then each pixel becomes its chromaticity
(two opponent channels of colour divided by brightness, so shading and light direction mostly
cancel) and a damped brightness. Both are per-pixel maps, so render-compare's sprites and
its sums over a part's pixels work on them unchanged.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COMPARES"]  # the public part (docs/reference/public-api.md)

COMPARES = ("rgb", "robust")
DARK = 48.0  # grey levels added to the brightness a chromaticity is divided by (dark pixels)
CHROMA_SCALE = 96.0  # chromaticity in about the range of an RGB channel
BRIGHTNESS_WEIGHT = 0.5  # brightness counts half: shading differs between styles


def paper_of(image: np.ndarray) -> np.ndarray:
    """The paper colour of a manual image: the median of its one-pixel border (the model is
    framed with a margin, so the border is paper; the median ignores pixel noise)."""
    border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]]).astype(np.float32)
    return np.median(border, axis=0)


def features(image: np.ndarray, compare: str, paper: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) float32 features of an RGB uint8 image for ``compare`` (``rgb``: the pixels
    as they are); ``paper`` is the image's paper colour (default: white)."""
    x = image.astype(np.float32)
    if compare == "rgb":
        return x
    if paper is not None:
        x *= np.float32(255.0) / np.maximum(np.asarray(paper, np.float32), 1.0)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    brightness = (r + g + b) / np.float32(3.0)
    scale = np.float32(CHROMA_SCALE) / (brightness + np.float32(DARK))
    out = np.empty(x.shape, np.float32)
    out[..., 0] = (r - g) * scale
    out[..., 1] = (r + g - 2 * b) * (scale / 2)
    out[..., 2] = brightness * np.float32(BRIGHTNESS_WEIGHT)
    return out

"""Per-colour evidence maps: where the manual image shows a new part of a given colour.

The manual image (after the step) is compared with a clean render of the shape before the
step, both resampled to the working resolution and blurred against noise. A pixel is evidence
for colour c when it matches c up to the shading's brightness factor and it changed; an
unchanged pixel that already showed colour c (an old part of the same colour) is neutral.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image
from scipy.ndimage import gaussian_filter

from ..colors import rgb

# The manual shading multiplies a part's colour by a factor in [AMBIENT, AMBIENT + DIFFUSE];
# a little slack either side absorbs blur and resampling.
BRIGHTNESS = (0.42, 1.05)


def resample(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """An (H, W, 3) image as float32 at (height, width): block mean when the factor is whole."""
    img = np.asarray(image)
    h, w = img.shape[:2]
    if (h, w) == (height, width):
        return img.astype(np.float32)
    if h % height == 0 and w % width == 0:
        fy, fx = h // height, w // width
        return img.reshape(height, fy, width, fx, -1).mean(axis=(1, 3), dtype=np.float32)
    pil = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
    return np.asarray(pil.resize((width, height), Image.Resampling.BOX), dtype=np.float32)


def resample_depth(depth: np.ndarray, width: int, height: int) -> np.ndarray:
    """Depth at (height, width): nearest surface per block (background 0 only if all is)."""
    h, w = depth.shape
    if (h, w) == (height, width):
        return depth.astype(np.float32)
    if h % height or w % width:
        ys = (np.arange(height) + 0.5) * h / height
        xs = (np.arange(width) + 0.5) * w / width
        return depth[ys.astype(int)][:, xs.astype(int)].astype(np.float32)
    fy, fx = h // height, w // width
    far = np.where(depth > 0, depth, np.inf).reshape(height, fy, width, fx).min(axis=(1, 3))
    return np.where(np.isfinite(far), far, 0.0).astype(np.float32)


def color_match(image: np.ndarray, color: np.ndarray, tau: float) -> np.ndarray:
    """Soft match (0..1) of each pixel with `color` (0..255 RGB) up to a brightness factor."""
    v = np.asarray(color, np.float32)
    k = np.clip(image @ v / float(v @ v + 1e-6), *BRIGHTNESS)
    resid = image - k[..., None] * v
    d2 = np.einsum("hwc,hwc->hw", resid, resid)
    return np.exp(-d2 / np.float32(2.0 * tau * tau))


@dataclass
class Evidence:
    """The working-resolution image, the render of the shape before, and the change map."""

    image: np.ndarray  # (h, w, 3) float32, blurred
    before: np.ndarray  # (h, w, 3) float32, blurred
    before_fg: np.ndarray  # (h, w) bool: the shape before covers the pixel
    depth: np.ndarray  # (h, w) float32 eye distance of the shape before (0 background)
    changed: np.ndarray  # (h, w) float32 in 0..1
    tau_color: float

    @classmethod
    def build(cls, image: np.ndarray, before_color: np.ndarray, before_depth: np.ndarray,
              size: tuple[int, int], blur: float, tau_color: float,
              tau_change: float) -> Evidence:
        """Resample both images to `size` (w, h), blur them, and measure the change."""
        w, h = size
        img = resample(image, w, h)
        bef = resample(before_color, w, h)
        if blur > 0:
            img = gaussian_filter(img, (blur, blur, 0), mode="nearest")
            bef = gaussian_filter(bef, (blur, blur, 0), mode="nearest")
        depth = resample_depth(before_depth, w, h)
        diff = img - bef
        d2 = np.einsum("hwc,hwc->hw", diff, diff)
        changed = 1.0 - np.exp(-d2 / np.float32(2.0 * tau_change * tau_change))
        return cls(img, bef, depth > 0, depth, changed.astype(np.float32), tau_color)

    def score_map(self, color_code: int) -> np.ndarray:
        """Per-pixel evidence in -1..1 that a new part of this LDraw colour shows there.

        +1: matches the colour and changed; 0: matches but unchanged over an old part (it may
        be hidden behind an old part of the same colour); -1: does not match, or unchanged
        background.
        """
        c = np.array(rgb(color_code), np.float32) * 255.0
        m = color_match(self.image, c, self.tau_color)
        fg = self.before_fg.astype(np.float32)
        return m * (2.0 * self.changed + (1.0 - self.changed) * fg) - 1.0

"""Per-colour evidence maps: where the manual image shows a new part of a given colour.

The manual image (after the step) is compared with a clean render of the shape before the
step, both resampled to the working resolution and blurred against noise. A pixel is evidence
for colour c at brightness k when it matches k x c and it changed; an unchanged pixel that
already showed that colour (an old part of the same colour) is neutral.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from PIL import Image

from ..colors import rgb
from .blur import gaussian_blur
from .table import ScoreTable, TableStore, region_index

# Brightness levels at which the evidence of a colour is tabulated (the manual shades a
# part's colour by a factor in 0.5..1; templates say which factor each point gets).
LEVELS = np.linspace(0.5, 1.0, 11, dtype=np.float32)
LUMA = np.array([0.299, 0.587, 0.114], np.float32)
NOISE_PER_BLUR_PX = 25.0  # estimated noise sigma per pixel of adaptive blur
MAX_BLUR = 3.0  # px
NOISE_TAU_GAIN = 2.0  # how much the noise left after blurring widens the colour match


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


@dataclass(frozen=True)
class Before:
    """The clean render of the shape before at the working size, with what the noise estimate
    needs of it: the same for every noisy copy of a step, so an assembler may reuse it."""

    color: np.ndarray  # (h, w, 3) float32, not blurred
    depth: np.ndarray  # (h, w) float32 eye distance (0 background)
    whole: bool  # colour values are whole numbers (an unresampled 8-bit render)
    back: np.ndarray  # (h, w) bool: white background
    mid: np.ndarray  # (h, w) bool: mid-tone pixels
    fg: np.ndarray  # (h, w) float32: 1 where the shape covers the pixel
    _blurred: dict[float, np.ndarray] = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def of(cls, color: np.ndarray, depth: np.ndarray, size: tuple[int, int]) -> Before:
        """Resample a render (colour, depth) to `size` (w, h)."""
        w, h = size
        col = resample(color, w, h)
        luma = col @ LUMA
        whole = color.dtype == np.uint8 and color.shape[:2] == (h, w)
        d = resample_depth(depth, w, h)
        arrays = (col, d, luma > 254.5, (luma > 40) & (luma < 215), (d > 0).astype(np.float32))
        for a in arrays:
            a.setflags(write=False)  # shared by the copies of a step
        return cls(arrays[0], arrays[1], whole, *arrays[2:])

    def blurred(self, sigma: float) -> np.ndarray:
        """The colour blurred by `sigma` px, computed once per sigma: noisy copies of a step
        often share it (the blur is capped at MAX_BLUR, which any noise over about 75 reaches)."""
        hit = self._blurred.get(sigma)
        if hit is None:
            hit = gaussian_blur(self.color, sigma)
            hit.setflags(write=False)
            self._blurred[sigma] = hit
        return hit


@dataclass
class Evidence:
    """The working-resolution image, the render of the shape before, and the change map."""

    image: np.ndarray  # (h, w, 3) float32, blurred
    before: np.ndarray  # (h, w, 3) float32, blurred
    before_fg: np.ndarray  # (h, w) float32: 1 where the shape before covers the pixel
    depth: np.ndarray  # (h, w) float32 eye distance of the shape before (0 background)
    changed: np.ndarray  # (h, w) float32 in 0..1
    tau_color: float
    roi: tuple[int, int, int, int]  # rows r0:r1, cols c0:c1 around the changed pixels
    _terms: tuple | None = field(default=None, repr=False, compare=False)
    _local: np.ndarray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def build(
        cls,
        image: np.ndarray,
        before: Before,
        blur: float,
        tau_color: float,
        tau_change: float,
        roi_margin: int,
    ) -> Evidence:
        """Resample the image to the size of `before`, blur both, and measure the change."""
        h, w = before.depth.shape
        img = resample(image, w, h)
        # noise adaptation: blur more and widen the matches the noisier the image looks
        whole = before.whole and image.dtype == np.uint8 and image.shape[:2] == (h, w)
        sigma = noise_sigma(img, before.color, before.back, before.mid, whole)
        blur = max(blur, min(sigma / NOISE_PER_BLUR_PX, MAX_BLUR))
        left = sigma * (1.0 if blur < 0.3 else 1.0 / (2.0 * np.sqrt(np.pi) * blur))
        tau_color = float(np.hypot(tau_color, NOISE_TAU_GAIN * left))
        tau_change = float(np.hypot(tau_change, NOISE_TAU_GAIN * left))
        bef = before.color
        if blur > 0:
            img = gaussian_blur(img, blur)
            bef = before.blurred(blur)
        depth = before.depth
        d2 = _squared_norms(img, bef)
        changed = 1.0 - np.exp(-d2 / np.float32(2.0 * tau_change * tau_change))
        return cls(
            img,
            bef,
            before.fg,
            depth,
            changed,
            tau_color,
            _roi(changed > 0.5, roi_margin),
        )

    def _roi_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The image in the region of interest, its |I|^2 and the change weight there: the
        same for every colour, so computed once."""
        if self._terms is None:
            r0, r1, c0, c1 = self.roi
            ch = self.changed[r0:r1, c0:c1]
            weight = 2.0 * ch + (1.0 - ch) * self.before_fg[r0:r1, c0:c1]
            img = self.image[r0:r1, c0:c1]
            self._terms = (img, _squared_norms(img, img[:0]), weight)
        return self._terms

    def _region_index(self) -> np.ndarray:
        """`table.region_index` of this image and region: the same for every colour."""
        if self._local is None:
            self._local = region_index(self.changed.shape, self.roi)
        return self._local

    def score_table(
        self, color_code: int, store: TableStore | None = None, slot: int = 0
    ) -> ScoreTable:
        """Evidence that a new part of this LDraw colour, shaded to each brightness level,
        shows at each pixel: a (len(LEVELS), (h + 2) * (w + 2)) table in -1..1 padded by a
        border of -1 (`scoring.pad`), computed where it is read (`table.ScoreTable`).

        +1: the pixel matches and changed; 0: it matches but is unchanged over an old part (an
        old part of the same colour may look the same); -1: no match, or unchanged background.
        Only the region of interest around the change is evaluated; outside it is -1.
        The table's memory is `slot` of `store` when given (`ScoreTable.empty`).
        """
        c = np.array(rgb(color_code), np.float32) * 255.0
        img, sq, weight = self._roi_terms()
        # |I - k c|^2 = |I|^2 - 2 k (I . c) + k^2 |c|^2; the product stays whole-region (BLAS
        # gives a pixel other bits at another place in its blocks)
        cc = float(c @ c)
        return ScoreTable.empty(
            self.changed.shape,
            self.roi,
            self._region_index(),
            store,
            slot,
            sq=sq,
            dot=img @ c,
            weight=weight,
            two_k=(2.0 * LEVELS).astype(np.float32),
            kk_cc=(LEVELS * LEVELS * cc).astype(np.float32),
            inv=np.float32(-1.0 / (2.0 * self.tau_color * self.tau_color)),
        )


@numba.njit(cache=True, nogil=True)
def _squared_norms(a, b):  # pragma: no cover - compiled
    """(h, w) float32 |a - b|^2 of (h, w, 3) float32 images (|a|^2 when `b` is empty), summed
    over the channels left to right as `np.einsum("hwc,hwc->hw", d, d)` sums them."""
    h, w, _ = a.shape
    out = np.empty((h, w), np.float32)
    for y in range(h):
        for x in range(w):
            d0, d1, d2 = a[y, x, 0], a[y, x, 1], a[y, x, 2]
            if len(b):
                d0, d1, d2 = d0 - b[y, x, 0], d1 - b[y, x, 1], d2 - b[y, x, 2]
            out[y, x] = (d0 * d0 + d1 * d1) + d2 * d2
    return out


def noise_sigma(
    image: np.ndarray, before: np.ndarray, back: np.ndarray, mid: np.ndarray, whole: bool
) -> float:
    """Robust estimate of the per-channel noise sigma of `image` (0..255 units) from its
    residual against the clean render of the shape before. On the white background (`back`)
    the positive half of the noise is clipped away, so the 75th percentile of |residual| there
    is the median of |noise| (0.674 sigma); elsewhere the 25th percentile of |residual| over
    mid-tone parts (`mid`, 0.319 sigma), which tolerates the pixels the new parts changed.
    `whole`: both images hold whole numbers 0..255, so the percentile is found from counts
    (the same value as `np.percentile`, without sorting)."""
    if back.sum() >= 2000:
        return float(_percentile(image, before, back, 75, whole) / 0.6745)
    if mid.sum() >= 500:
        return float(_percentile(image, before, mid, 25, whole) / 0.3186)
    return 0.0


def _percentile(
    image: np.ndarray, before: np.ndarray, mask: np.ndarray, q: int, whole: bool
) -> np.float32:
    """`np.percentile(|image - before|[mask], q)` (float32, linear interpolation)."""
    if not whole:
        return np.percentile(np.abs(image[mask] - before[mask]), q)
    # the masked |residual|s are whole numbers 0..255: their order statistics come from counts
    cum = np.cumsum(_residual_counts(image, before, mask))
    n = 3 * int(np.count_nonzero(mask))
    # numpy's "linear" method: the virtual index (n - 1) q / 100 between two order statistics
    virtual = (n - 1) * (q / 100)
    lo = min(int(np.floor(virtual)), n - 1)
    hi = min(lo + 1, n - 1)
    t = virtual - lo if virtual < n - 1 else 0.0
    a = _order_statistic(cum, lo)
    b = a if a == 255 or cum[a] > hi else _order_statistic(cum, hi)
    a, b = np.float32(a), np.float32(b)
    diff = b - a
    return b - diff * (1 - t) if t >= 0.5 else a + diff * t


def _order_statistic(cum: np.ndarray, i: int) -> int:
    """The i-th smallest (from 0) residual, given `cum[v]`, the count of residuals <= v; 255
    when no more than i of them lie below 255 (a residual of 255 is read as 255 either way)."""
    return int(np.searchsorted(cum[:255], i, side="right"))


@numba.njit(cache=True, nogil=True)
def _residual_counts(image, before, mask):  # pragma: no cover - compiled
    """How many masked (pixel, channel) pairs have each byte value of |image - before| (the
    float32 difference truncated to a byte, as `astype(np.uint8)`), (256,) int64."""
    counts = np.zeros(256, np.int64)
    h, w, c = image.shape
    for y in range(h):
        for x in range(w):
            if mask[y, x]:
                for k in range(c):
                    counts[np.uint8(abs(image[y, x, k] - before[y, x, k]))] += 1
    return counts


def _roi(mask: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """Bounding box (r0, r1, c0, c1) of the True pixels grown by `margin`; empty if none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return 0, 0, 0, 0
    h, w = mask.shape
    return (
        max(rows[0] - margin, 0),
        min(rows[-1] + 1 + margin, h),
        max(cols[0] - margin, 0),
        min(cols[-1] + 1 + margin, w),
    )


def level_index(shade: np.ndarray) -> np.ndarray:
    """The nearest entry of LEVELS for each brightness."""
    return np.abs(np.asarray(shade)[:, None] - LEVELS[None, :]).argmin(axis=1).astype(np.int64)

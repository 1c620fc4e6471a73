"""Gaussian blur of an (h, w, c) float32 image along its two image axes, exactly as
`scipy.ndimage.gaussian_filter(image, (s, s, 0), mode="nearest")` computes it (the same kernel,
the same float64 sums in the same order, float32 between the passes), several times faster:
the assembler blurs two 512² images per call (docs/models/default-assembler.md, "Speed")."""

from __future__ import annotations

import numba
import numpy as np

TRUNCATE = 4.0  # scipy's default: the kernel reaches 4 sigma


def gaussian_kernel(sigma: float) -> np.ndarray:
    """scipy's order-0 kernel for `sigma` (radius int(4 sigma + 0.5)), float64, summing to 1."""
    radius = int(TRUNCATE * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (float(sigma) * float(sigma)) * x**2)
    return phi / phi.sum()


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """`image` (h, w, c) float32 blurred by `sigma` px along rows and columns (edges repeat)."""
    img = np.ascontiguousarray(image, dtype=np.float32)
    h, w, c = img.shape
    weights = gaussian_kernel(sigma)
    mid = np.empty_like(img)
    out = np.empty_like(img)
    _along_axis0(img.reshape(h, w * c), mid.reshape(h, w * c), weights)
    _along_axis1(mid, out, weights)
    return out


@numba.njit(cache=True, nogil=True)
def _along_axis0(src, dst, weights):  # pragma: no cover - compiled
    """Correlate along axis 0 of (h, k) float32 with a symmetric kernel (nearest edges)."""
    h, k = src.shape
    r = len(weights) // 2
    acc = np.empty(k, np.float64)
    for i in range(h):
        w0 = weights[r]
        for m in range(k):
            acc[m] = np.float64(src[i, m]) * w0
        for j in range(r, 0, -1):
            a = max(i - j, 0)
            b = min(i + j, h - 1)
            wj = weights[r - j]
            for m in range(k):
                acc[m] += (np.float64(src[a, m]) + np.float64(src[b, m])) * wj
        for m in range(k):
            dst[i, m] = np.float32(acc[m])


@numba.njit(cache=True, nogil=True)
def _along_axis1(src, dst, weights):  # pragma: no cover - compiled
    """Correlate along axis 1 of (h, w, c) float32 with a symmetric kernel (nearest edges).
    A row is one flat line of w * c values, where a shift of j columns is c * j values; the
    inner loops run over slices so that they vectorise."""
    h, w, c = src.shape
    r = len(weights) // 2
    k = w * c
    acc = np.empty(k, np.float64)
    for i in range(h):
        row = src[i].reshape(k)
        w0 = weights[r]
        for m in range(k):
            acc[m] = np.float64(row[m]) * w0
        for j in range(r, 0, -1):
            wj = weights[r - j]
            lo = min(j, w)  # columns x < j read the first column on their left
            hi = max(w - j, lo)  # columns x >= w - j read the last column on their right
            for x in range(lo):
                b = min(x + j, w - 1)
                for ch in range(c):
                    acc[x * c + ch] += (np.float64(row[ch]) + np.float64(row[b * c + ch])) * wj
            n = (hi - lo) * c
            left = row[(lo - j) * c : (lo - j) * c + n]
            right = row[(lo + j) * c : (lo + j) * c + n]
            middle = acc[lo * c : lo * c + n]
            for t in range(n):
                middle[t] += (np.float64(left[t]) + np.float64(right[t])) * wj
            for x in range(hi, w):
                a = max(x - j, 0)
                for ch in range(c):
                    acc[x * c + ch] += (
                        np.float64(row[a * c + ch]) + np.float64(row[(w - 1) * c + ch])
                    ) * wj
        out = dst[i].reshape(k)
        for m in range(k):
            out[m] = np.float32(acc[m])

"""One colour's evidence table, computed entry by entry where it is first read.

The table is (levels, (h + 2) * (w + 2)) float32 in -1..1, laid out and valued as
`Evidence.score_table` describes; candidate scoring and footprints read only a small part of it
(docs/models/default-assembler.md, "Speed"), so an entry is computed the first time it is read.
Every entry is the same float32 arithmetic as the whole-map computation: the exponent and the
product with the change weight in compiled loops, numpy's own `exp` in between (on a contiguous
float32 array, which gives each element the same bits wherever it sits), so the values are equal to
the bit whatever order they are asked for in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np


@dataclass(frozen=True)
class ScoreTable:
    """The evidence of one colour: `values` holds an entry where `done` is 1.

    An entry (level l, padded pixel p) sits at flat index l * P + p (P = (h + 2) * (w + 2)).
    Inside the region of interest it is exp(((|I|^2 - 2k I.c) + k^2 |c|^2) inv) weight - 1;
    on the border and outside the region it is -1. Pixels a placed part explained
    (`explain`) are capped at 0.
    """

    values: np.ndarray  # (L, P) float32
    done: np.ndarray  # (L, P) uint8: 1 where `values` is computed (2 briefly, while queued)
    neutral: np.ndarray  # (P,) bool: explained pixels
    sq: np.ndarray  # (rh, rw) float32 |I|^2 over the region of interest
    dot: np.ndarray  # (rh, rw) float32 I . c over the region
    weight: np.ndarray  # (rh, rw) float32 change weight over the region
    local: np.ndarray  # (P,) int64: each padded pixel's flat index in the region, or -1
    two_k: np.ndarray  # (L,) float32: 2 k per level
    kk_cc: np.ndarray  # (L,) float32: k^2 |c|^2 per level
    inv: np.float32  # -1 / (2 tau^2)
    roi: tuple[int, int, int, int]  # rows r0:r1, cols c0:c1 of the unpadded image
    width: int  # w + 2, the padded row length

    @classmethod
    def empty(
        cls,
        shape: tuple[int, int],
        roi: tuple[int, int, int, int],
        local: np.ndarray,
        store: TableStore | None = None,
        slot: int = 0,
        **terms,
    ) -> ScoreTable:
        """A table of nothing computed yet for an (h, w) image; `local` is its `region_index`
        for `roi`, `terms` are the fields from `sq` to `weight` and from `two_k` to `inv`.
        Its memory is `slot` of `store` when given (which a later table of that slot reuses)."""
        store = store or TableStore()
        return cls(
            *store.take(slot, (len(terms["two_k"]), len(local))),
            local=local,
            roi=roi,
            width=shape[1] + 2,
            **terms,
        )

    def fill(self, missing: np.ndarray) -> None:
        """Compute the entries at the flat indices `missing` (each once, none computed)."""
        if not len(missing):
            return
        sq, dot, weight = self.sq.ravel(), self.dot.ravel(), self.weight.ravel()
        m = _exponents_at(missing, self.local, sq, dot, self.two_k, self.kk_cc, self.inv)
        np.exp(m, out=m)
        _store(missing, self.local, m, weight, self.neutral, self.values.ravel(), self.done.ravel())

    def read(self, index: np.ndarray) -> np.ndarray:
        """The entries at the flat indices `index` (any shape), computed where missing."""
        index = np.asarray(index, np.int64)
        self.fill(_missing(index.ravel(), self.done.ravel()))
        return self.values.ravel()[index]

    def full(self) -> np.ndarray:
        """The whole table (L, P), every entry computed (the ground fallback reads it all)."""
        self.fill(_missing(np.arange(self.values.size, dtype=np.int64), self.done.ravel()))
        return self.values

    def explain(self, pixels: np.ndarray) -> None:
        """Cap the evidence of these padded pixels at 0 at every level: a placed part of this
        colour explains them, so they stop counting for the next part."""
        _cap(np.asarray(pixels, np.int64), self.values, self.done, self.neutral)


@dataclass
class TableStore:
    """Memory for score tables, kept from one step to the next: fresh 12 MB tables cost more
    in page faults than computing the entries that are read."""

    slots: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)

    def take(self, slot: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Slot's (values, done, neutral) arrays for a (levels, P) table, nothing computed
        or explained; the table that held the slot before must no longer be used."""
        hit = self.slots.get(slot)
        if hit is None or hit[0].shape != size:
            hit = (np.empty(size, np.float32), np.zeros(size, np.uint8), np.zeros(size[1], bool))
            self.slots[slot] = hit
        else:
            hit[1].fill(0)
            hit[2].fill(False)
        return hit


@numba.njit(cache=True, nogil=True)
def _missing(index, done):  # pragma: no cover - compiled
    """The distinct non-negative entries of `index` not computed yet, in order of first
    appearance; they are marked queued (2) in `done`."""
    out = np.empty(len(index), np.int64)
    k = 0
    for e in index:
        if e >= 0 and done[e] == 0:
            done[e] = 2
            out[k] = e
            k += 1
    return out[:k]


def region_index(shape: tuple[int, int], roi: tuple[int, int, int, int]) -> np.ndarray:
    """(P,) int64: the flat index in the region of interest of each pixel of the padded
    (h + 2, w + 2) image, -1 outside the region (and on the border)."""
    h, w = shape
    r0, r1, c0, c1 = roi
    out = np.full((h + 2, w + 2), -1, np.int64)
    rh, rw = max(r1 - r0, 0), max(c1 - c0, 0)
    out[1 + r0 : 1 + r0 + rh, 1 + c0 : 1 + c0 + rw] = np.arange(rh * rw).reshape(rh, rw)
    return out.ravel()


@numba.njit(cache=True, nogil=True)
def _exponents_at(missing, local, sq, dot, two_k, kk_cc, inv):  # pragma: no cover - compiled
    """(K,) float32: ((sq - dot 2k) + k^2 cc) inv of each entry in the region (0 elsewhere),
    rounded to float32 after each operation."""
    size = len(local)
    out = np.empty(len(missing), np.float32)
    for j in range(len(missing)):
        e = missing[j]
        level = e // size
        q = local[e - level * size]
        if q >= 0:
            out[j] = ((sq[q] - dot[q] * two_k[level]) + kk_cc[level]) * inv
        else:
            out[j] = 0.0
    return out


@numba.njit(cache=True, nogil=True)
def _store(missing, local, m, weight, neutral, values, done):  # pragma: no cover - compiled
    """values[e] = exp-term m weight - 1 in the region (-1 elsewhere), capped at 0 on
    explained pixels; the entries become computed."""
    size = len(local)
    one, zero = np.float32(1.0), np.float32(0.0)
    for j in range(len(missing)):
        e = missing[j]
        p = e % size
        q = local[p]
        v = m[j] * weight[q] - one if q >= 0 else -one
        if neutral[p] and v > zero:
            v = zero
        values[e] = v
        done[e] = 1


@numba.njit(cache=True, nogil=True)
def _cap(pixels, values, done, neutral):  # pragma: no cover - compiled
    """Mark `pixels` explained and cap their computed entries at 0 on every level."""
    zero = np.float32(0.0)
    for p in pixels:
        neutral[p] = True
        for level in range(values.shape[0]):
            if done[level, p] == 1 and values[level, p] > zero:
                values[level, p] = zero

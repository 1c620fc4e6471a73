"""render-rank's features of each candidate (docs/models/render-rank.md, "Features").

The energy terms come from render-compare's frame (the manual, the render of the rest and its
depth): for a candidate's pasted sprite, the squared error of its own visible pixels and of
the rest there (their difference is render-compare's dE), the visible and off-image pixel
counts, the shares of its pixels it explains better than the rest (inliers) or badly
(outliers), and how much of its footprint falls where the rest already disagrees with the
manual. Around them: normalised forms, ranks, the gap to the best and to the current pose,
validity on the predicted shape, which set found it, render-compare's own pick, the offset
from the assembler's pose, the part's size and its twins in the step. ``FEATURES`` names the
columns in order; the shipped model's card lists them.
"""

from __future__ import annotations

import numpy as np

from benchmark.correctors.render_compare import BIG
from benchmark.correctors.sprites import Placed

from .candidates import FROM_CURRENT, FROM_RC, FROM_SWEEP, VALID

FEATURES = (
    "gain",  # (dE - dE of the current pose) / (sprite pixels x unit)
    "de_sprite",  # dE / (sprite pixels x unit)
    "de_visible",  # dE / (visible pixels x unit)
    "gap_best",  # (dE - the best dE among the candidates) / (sprite pixels x unit)
    "rank",  # rank of dE among the candidates (0 best)
    "rough_rank",  # rank of the cheap dE among the cheaply scored candidates
    "visible",  # visible / sprite pixels
    "off_image",  # off-image / sprite pixels
    "own_err",  # own squared error per visible pixel / unit
    "rest_err",  # the rest's squared error per visible pixel / unit
    "inliers",  # share of visible pixels the candidate explains better than the rest
    "outliers",  # share of visible pixels with own error > unit
    "rest_bad",  # share of visible pixels where the rest disagrees with the manual (> unit)
    "removed",  # the rest's error it removes / the rest's total error over the image
    "validity",  # VALID, LOOSE or HARD
    "is_current",
    "from_rc",
    "from_sweep",
    "rc_pick",  # render-compare would move the part here
    "rc_moves",  # render-compare would move the part (anywhere)
    "dx",  # |offset| from the assembler's pose, half studs / plates
    "dy",
    "dz",
    "dplane",
    "yaw_changed",
    "sprite_px",  # the part's sprite pixels / 1000
    "twins",  # other parts of the same type in the step
    "broken",  # share of the image where the rest disagrees with the manual (> unit)
    "n_cands",
    "n_better_valid",  # valid candidates whose dE beats the current pose's by the margin
)


def terms(placed: Placed, got, unit: float) -> np.ndarray:
    """(own, rest, visible, off, inliers, outliers, rest_bad) of one pasted sprite from its
    render-compare ``visible_errors`` ``got``: own and rest are squared-error sums over its
    visible pixels, so own - rest + off * BIG is its dE."""
    if got is None:
        return np.array([0.0, 0.0, 0.0, float(placed.sprite.size), 0.0, 0.0, 0.0])
    own, rest, off = got
    return np.array(
        [
            float(own.sum()),
            float(rest.sum()),
            float(own.size),
            off,
            float(np.count_nonzero(own < rest)),
            float(np.count_nonzero(own > unit)),
            float(np.count_nonzero(rest > unit)),
        ]
    )


def de_of(t: np.ndarray) -> float:
    """render-compare's dE from :func:`terms`."""
    return float(t[0] - t[1] + t[3] * float(BIG))


def _ranks(values: np.ndarray) -> np.ndarray:
    out = np.empty(len(values), np.float64)
    out[np.argsort(values, kind="stable")] = np.arange(len(values))
    return out


def feature_matrix(
    t: np.ndarray,
    rough: np.ndarray,
    sources: np.ndarray,
    validity: np.ndarray,
    offsets: np.ndarray,
    rc_pick: int | None,
    need: float,
    context: dict[str, float],
    unit: float,
) -> np.ndarray:
    """(candidates, len(FEATURES)) float32: row 0 is the current pose; ``t`` holds each
    row's :func:`terms`, ``offsets`` (dx, dy, dz, yaw changed) from the assembler's pose,
    ``context`` the part's and step's numbers (sprite_px, twins, broken, rest_total)."""
    n = len(t)
    size = max(context["sprite_px"], 1.0)
    vis = np.maximum(t[:, 2], 1.0)
    de = t[:, 0] - t[:, 1] + t[:, 3] * float(BIG)
    scale = size * unit
    rough_rank = np.where(np.isfinite(rough), _ranks(np.where(np.isfinite(rough), rough, 1e30)), n)
    pick = np.zeros(n)
    if rc_pick is not None:
        pick[rc_pick] = 1.0
    better = float(np.count_nonzero((validity == VALID) & (de < de[0] - need)))
    cols = {
        "gain": (de - de[0]) / scale,
        "de_sprite": de / scale,
        "de_visible": de / (vis * unit),
        "gap_best": (de - de.min()) / scale,
        "rank": _ranks(de),
        "rough_rank": rough_rank,
        "visible": t[:, 2] / size,
        "off_image": t[:, 3] / size,
        "own_err": t[:, 0] / (vis * unit),
        "rest_err": t[:, 1] / (vis * unit),
        "inliers": t[:, 4] / vis,
        "outliers": t[:, 5] / vis,
        "rest_bad": t[:, 6] / vis,
        "removed": (t[:, 1] - t[:, 0]) / max(context["rest_total"], 1.0),
        "validity": validity.astype(np.float64),
        "is_current": (sources & FROM_CURRENT > 0).astype(np.float64),
        "from_rc": (sources & FROM_RC > 0).astype(np.float64),
        "from_sweep": (sources & FROM_SWEEP > 0).astype(np.float64),
        "rc_pick": pick,
        "rc_moves": np.full(n, float(rc_pick is not None)),
        "dx": np.abs(offsets[:, 0]),
        "dy": np.abs(offsets[:, 1]),
        "dz": np.abs(offsets[:, 2]),
        "dplane": np.hypot(offsets[:, 0], offsets[:, 2]),
        "yaw_changed": offsets[:, 3],
        "sprite_px": np.full(n, size / 1000.0),
        "twins": np.full(n, context["twins"]),
        "broken": np.full(n, context["broken"]),
        "n_cands": np.full(n, float(n)),
        "n_better_valid": np.full(n, better),
    }
    return np.column_stack([cols[name] for name in FEATURES]).astype(np.float32)

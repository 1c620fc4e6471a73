"""Evidence internals that speed work replaced: they must equal the plain numpy computation."""

from __future__ import annotations

import numpy as np

from legoeca.assemblers.evidence import _percentile, noise_sigma


def test_histogram_percentile_equals_numpy():
    rng = np.random.default_rng(1)
    for trial in range(400):
        h, w = rng.integers(5, 60, 2)
        if trial % 2:
            img = rng.integers(0, 256, (h, w, 3)).astype(np.float32)
        else:  # white background with clipped noise, as the manual images have
            noise = np.abs(rng.normal(0, rng.uniform(1, 100), (h, w, 3)))
            img = np.clip(255 - noise.round(), 0, 255).astype(np.float32)
        bef = rng.integers(0, 256, (h, w, 3)).astype(np.float32)
        mask = rng.random((h, w)) < rng.uniform(0.05, 1)
        if not mask.any():
            continue
        for q in (25, 75, 90):
            ref = np.percentile(np.abs(img[mask] - bef[mask]), q)
            got = _percentile(img, bef, mask, q, True)
            assert got == ref and type(got) is type(ref), (trial, q, got, ref)


def test_noise_sigma_whole_and_general_paths_agree():
    rng = np.random.default_rng(2)
    bef = np.full((80, 80, 3), 255.0, np.float32)
    img = np.clip(np.rint(bef + rng.normal(0, 30, bef.shape)), 0, 255).astype(np.float32)
    back, mid = np.ones((80, 80), bool), np.zeros((80, 80), bool)
    fast = noise_sigma(img, bef, back, mid, True)
    assert fast == noise_sigma(img, bef, back, mid, False)
    assert 25 < fast < 35

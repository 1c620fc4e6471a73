"""The assembler's compiled kernels equal their numpy/scipy definitions bit for bit (the
Gaussian blur, candidate scoring), and the shape before is blurred once per sigma for all the
noisy copies of a step."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from legoeca.assemblers.blur import gaussian_blur
from legoeca.assemblers.evidence import Before


@pytest.mark.parametrize("shape", [(1, 1, 3), (3, 2, 3), (7, 5, 3), (40, 33, 3), (64, 64, 1)])
@pytest.mark.parametrize("sigma", [0.2, 0.5, 1.0, 1.7, 2.999, 3.0, 6.5])
def test_blur_equals_scipy_bit_for_bit(shape, sigma):
    rng = np.random.default_rng(len(shape) * 100 + int(sigma * 10))
    img = (rng.random(shape) * 255).astype(np.float32)
    want = gaussian_filter(img, (sigma, sigma, 0), mode="nearest")
    got = gaussian_blur(img, sigma)
    assert got.dtype == np.float32 and got.shape == img.shape
    assert np.array_equal(want.view(np.uint32), got.view(np.uint32))


def test_blur_of_a_noisy_render_equals_scipy():
    rng = np.random.default_rng(3)
    img = np.zeros((96, 128, 3), np.float32)
    img[20:60, 30:90] = (200, 30, 40)
    img = np.clip(img + rng.normal(0, 120, img.shape), 0, 255).round().astype(np.float32)
    want = gaussian_filter(img, (3.0, 3.0, 0), mode="nearest")
    assert np.array_equal(want.view(np.uint32), gaussian_blur(img, 3.0).view(np.uint32))


def test_the_shape_before_is_blurred_once_per_sigma():
    color = np.random.default_rng(0).integers(0, 256, (32, 32, 3)).astype(np.uint8)
    before = Before.of(color, np.ones((32, 32), np.float32), (32, 32))
    a = before.blurred(3.0)
    assert before.blurred(3.0) is a and not a.flags.writeable
    b = before.blurred(1.5)
    assert b is not a
    want = gaussian_filter(before.color, (1.5, 1.5, 0), mode="nearest")
    assert np.array_equal(b, want)


def _numpy_scores(points, rows, poses, table, depth_map, proj, tol):
    """The plain numpy formulation of candidate scoring (the definition it must equal)."""
    from legoeca.assemblers.scoring import _project, _visible

    flat, depth, _ = _project(points, poses, proj, depth_map.shape)
    e = table.ravel()[flat + (np.asarray(rows, np.int64) * table.shape[1])[None, :]]
    vis = _visible(flat, depth, depth_map, tol)
    return np.where(vis, e, np.float32(0.0)).sum(axis=1)


def test_compiled_scoring_equals_numpy_bit_for_bit():
    from legoeca.assemblers.scoring import score_points
    from legoeca.assemblers.templates import Projection
    from legoeca.camera import Camera

    rng = np.random.default_rng(5)
    h, w = 60, 80
    proj = Projection.of(Camera((0.0, 0.0, 0.0), 100.0, width=w, height=h))
    table = rng.uniform(-1, 1, (11, (h + 2) * (w + 2))).astype(np.float32)
    depth_map = np.where(rng.random((h + 2, w + 2)) < 0.5, 0, rng.uniform(100, 900, (h + 2, w + 2)))
    depth_map = depth_map.astype(np.float32)
    points = rng.uniform(-60, 60, (300, 3))
    rows = rng.integers(0, 11, 300)
    poses = np.column_stack([rng.integers(-40, 40, (2500, 3)), rng.integers(0, 4, 2500)]).astype(
        np.int32
    )
    got = score_points(points, rows, poses, table, depth_map, proj, 6.0, chunk=700)
    want = _numpy_scores(points, rows, poses, table, depth_map, proj, 6.0)
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
    assert (got != 0).mean() > 0.9  # the poses do read evidence

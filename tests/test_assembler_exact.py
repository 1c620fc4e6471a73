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


def _unique_rows_definition(shape, part, yaws):
    """Connection candidates as first written: `np.unique(rows, axis=0)` of sorted free points."""
    from legoeca.assemblers.lifting import pairings

    rows = [
        np.column_stack([t, np.full(len(t), yaw, np.int32)])
        for t, yaw in pairings(shape.free_studs(), shape.free_antistuds(), part, yaws)
    ]
    poses, votes = np.unique(np.concatenate(rows), axis=0, return_counts=True)
    keep = poses[:, 1] >= 0
    return poses[keep], votes[keep]


def test_connection_candidates_equal_unique_rows():
    """The int64-key unique gives the rows, order and vote counts of a row-wise unique, on
    shapes of every size along real manuals (negative translations included)."""
    from legoeca.assemblers.lifting import _key_rows, _row_keys, connection_candidates
    from legoeca.assembly import Assembly
    from legoeca.manual import ManualConfig, generate_manual

    t = np.array([[-32768, -5, 32767], [0, 0, 0], [-1, 7, -2]], np.int32)
    assert np.array_equal(_key_rows(_row_keys(t, 3)), np.column_stack([t, np.full(3, 3)]))
    checked = 0
    for seed in (0, 1):
        m = generate_manual(seed, ManualConfig(min_steps=6, max_steps=8))
        shape = Assembly()
        for step in m.steps:
            studs, anti = shape.free_points()
            assert set(map(tuple, studs.tolist())) == set(map(tuple, shape.free_studs().tolist()))
            assert set(map(tuple, anti.tolist())) == set(
                map(tuple, shape.free_antistuds().tolist())
            )
            for p in step.parts:
                part = shape.catalog[p.part_id]
                if len(shape):
                    got = connection_candidates(shape, part, part.distinct_yaws)
                    want = _unique_rows_definition(shape, part, part.distinct_yaws)
                    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
                    assert got[0].dtype == np.int32
                    checked += 1
            for p in step.parts:
                shape.add(p, check=False)
    assert checked > 10


def _numpy_levels(ev, color_code, levels):
    """The ROI rows of `Evidence.score_maps` as first written: one numpy pass per operation."""
    from legoeca.assemblers.evidence import LEVELS
    from legoeca.colors import rgb

    c = np.array(rgb(color_code), np.float32) * 255.0
    r0, r1, c0, c1 = ev.roi
    ch = ev.changed[r0:r1, c0:c1]
    weight = 2.0 * ch + (1.0 - ch) * ev.before_fg[r0:r1, c0:c1]
    img = ev.image[r0:r1, c0:c1]
    sq = np.einsum("hwc,hwc->hw", img, img)
    dot = img @ c
    cc = float(c @ c)
    inv = np.float32(-1.0 / (2.0 * ev.tau_color * ev.tau_color))
    out = np.full((len(LEVELS), *sq.shape), -1.0, np.float32)
    m = np.empty_like(sq)
    for i, k in enumerate(LEVELS):
        if i in levels:
            np.multiply(dot, np.float32(2.0 * k), out=m)
            np.subtract(sq, m, out=m)
            m += np.float32(k * k * cc)
            m *= inv
            np.exp(m, out=m)
            np.multiply(m, weight, out=out[i])
            out[i] -= np.float32(1.0)
    return out


@pytest.mark.parametrize("levels", [None, [0], [3, 4, 9], [10, 2, 5, 6]])
def test_score_maps_equal_the_numpy_passes_bit_for_bit(levels):
    from legoeca.assemblers.evidence import LEVELS, Before, Evidence

    rng = np.random.default_rng(11)
    h, w = 90, 120
    before = np.full((h, w, 3), 255, np.uint8)
    before[30:70, 20:60] = (200, 40, 30)
    image = before.copy()
    image[10:50, 50:100] = (30, 90, 200)
    image = np.clip(image + rng.normal(0, 25, image.shape), 0, 255).round().astype(np.uint8)
    depth = np.where(before[..., 0] < 255, 500.0, 0.0).astype(np.float32)
    ev = Evidence.build(image, Before.of(before, depth, (w, h)), 0.0, 40, 24, 8)
    r0, r1, c0, c1 = ev.roi
    assert r1 - r0 > 20 and c1 - c0 > 20
    for color in (1, 4, 14, 71):
        got = ev.score_maps(color, levels).reshape(len(LEVELS), h + 2, w + 2)
        want = _numpy_levels(ev, color, set(range(len(LEVELS)) if levels is None else levels))
        roi = got[:, 1:-1, 1:-1][:, r0:r1, c0:c1]
        assert np.array_equal(roi.view(np.uint32), want.view(np.uint32))
        outside = np.ones((len(LEVELS), h + 2, w + 2), bool)
        outside[:, 1 + r0 : 1 + r1, 1 + c0 : 1 + c1] = False
        assert (got[outside] == -1.0).all()

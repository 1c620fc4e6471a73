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


def test_compiled_scoring_on_a_lazy_table_equals_numpy_on_the_full_table():
    """Scoring computes table entries as it reads them; its scores equal the numpy
    formulation over the whole table (computed by the numpy passes), with some entries
    computed beforehand and some pixels explained."""
    from legoeca.assemblers.scoring import score_points
    from legoeca.assemblers.templates import Projection
    from legoeca.camera import Camera

    rng = np.random.default_rng(5)
    ev = _evidence(60, 80)
    h, w = ev.changed.shape
    proj = Projection.of(Camera((0.0, 0.0, 0.0), 100.0, width=w, height=h))
    depth_map = np.where(rng.random((h + 2, w + 2)) < 0.5, 0, rng.uniform(100, 900, (h + 2, w + 2)))
    depth_map = depth_map.astype(np.float32)
    points = rng.uniform(-60, 60, (300, 3))
    rows = rng.integers(0, 11, 300)
    poses = np.column_stack([rng.integers(-8, 8, (2500, 3)), rng.integers(0, 4, 2500)])
    poses = poses.astype(np.int32)
    table = ev.score_table(4)
    explained = rng.choice(table.values.shape[1], 800, replace=False)
    table.read(rng.choice(table.values.size, 3000, replace=False))  # some entries already there
    table.explain(explained)
    got = score_points(points, rows, poses, table, depth_map, proj, 6.0, chunk=700)
    want_table = _numpy_table(ev, 4)
    want_table[:, explained] = np.minimum(want_table[:, explained], 0.0)
    want = _numpy_scores(points, rows, poses, want_table, depth_map, proj, 6.0)
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
    assert (got != np.round(got)).mean() > 0.8  # the poses read the region of interest
    assert 0.05 < (table.done == 1).mean() < 0.9  # ... but not the whole table
    assert not (table.done == 2).any()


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


def _numpy_levels(ev, color_code):
    """The ROI rows of the evidence table as first written: one numpy pass per operation."""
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
        np.multiply(dot, np.float32(2.0 * k), out=m)
        np.subtract(sq, m, out=m)
        m += np.float32(k * k * cc)
        m *= inv
        np.exp(m, out=m)
        np.multiply(m, weight, out=out[i])
        out[i] -= np.float32(1.0)
    return out


def _numpy_table(ev, color_code):
    """The whole padded (levels, (h + 2) * (w + 2)) table by the numpy passes, -1 outside the
    region of interest."""
    h, w = ev.changed.shape
    r0, r1, c0, c1 = ev.roi
    out = np.full((len(_numpy_levels(ev, color_code)), h + 2, w + 2), -1.0, np.float32)
    out[:, 1 + r0 : 1 + r1, 1 + c0 : 1 + c1] = _numpy_levels(ev, color_code)
    return out.reshape(len(out), -1)


def _evidence(h=90, w=120, noise=25.0, seed=11):
    """Evidence of a synthetic step: a red block before, a blue one added, Gaussian noise."""
    from legoeca.assemblers.evidence import Before, Evidence

    rng = np.random.default_rng(seed)
    before = np.full((h, w, 3), 255, np.uint8)
    before[h // 3 : 3 * h // 4, w // 6 : w // 2] = (200, 40, 30)
    image = before.copy()
    image[h // 9 : h // 2, 2 * w // 5 : 5 * w // 6] = (30, 90, 200)
    image = np.clip(image + rng.normal(0, noise, image.shape), 0, 255).round().astype(np.uint8)
    depth = np.where(before[..., 0] < 255, 500.0, 0.0).astype(np.float32)
    return Evidence.build(image, Before.of(before, depth, (w, h)), 0.0, 40, 24, 8)


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint32)


@pytest.mark.parametrize("color", [1, 4, 14, 71])
def test_full_table_equals_the_numpy_passes_bit_for_bit(color):
    ev = _evidence()
    r0, r1, c0, c1 = ev.roi
    assert r1 - r0 > 20 and c1 - c0 > 20 and (r1 - r0, c1 - c0) != ev.changed.shape
    got, want = ev.score_table(color).full(), _numpy_table(ev, color)
    assert got.shape == want.shape and np.array_equal(_bits(got), _bits(want))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lazy_reads_equal_the_full_table_bit_for_bit(seed):
    """Entries computed where they are read, in any order and batch, repeats and the border
    included, equal the whole-table numpy passes; explained pixels are capped at 0 whether
    their entries were computed before or after; `full` afterwards gives the same table."""
    rng = np.random.default_rng(seed)
    ev = _evidence(noise=(10.0, 60.0, 120.0)[seed], seed=seed)
    color = (1, 4, 14)[seed]
    want = _numpy_table(ev, color)
    table = ev.score_table(color)
    explained = np.zeros(want.shape[1], bool)
    for _ in range(6):
        index = rng.integers(0, want.size, (rng.integers(1, 50), rng.integers(1, 400)))
        got = table.read(index)
        assert np.array_equal(_bits(got), _bits(want.ravel()[index]))
        hit = rng.choice(want.shape[1], 300, replace=False)
        table.explain(hit)
        explained[hit] = True
        want[:, hit] = np.minimum(want[:, hit], 0.0)
    assert 0 < (table.done == 1).mean() < 0.5 and explained.any()
    assert np.array_equal(_bits(table.full()), _bits(want))
    assert (table.done == 1).all()


def test_a_reused_table_store_starts_clean():
    """A slot's memory passed from one table to the next keeps nothing of the first table:
    neither its entries nor its explained pixels."""
    from legoeca.assemblers.table import TableStore

    store, ev = TableStore(), _evidence()
    first = ev.score_table(4, store, 0)
    first.read(np.arange(0, first.values.size, 7))
    first.explain(np.arange(0, first.values.shape[1], 3))
    second = ev.score_table(1, store, 0)
    assert second.values is first.values  # the memory is reused ...
    assert np.array_equal(_bits(second.full()), _bits(_numpy_table(ev, 1)))  # ... not the data


def test_squared_norms_equal_einsum_bit_for_bit():
    from legoeca.assemblers.evidence import _squared_norms

    rng = np.random.default_rng(4)
    for scale in (1.0, 255.0, 3000.0):
        a = (rng.random((70, 90, 3)) * scale).astype(np.float32)
        b = (rng.random((70, 90, 3)) * scale).astype(np.float32)
        d = a - b
        assert np.array_equal(_bits(_squared_norms(a, b)), _bits(np.einsum("hwc,hwc->hw", d, d)))
        s = a[5:60, 7:80]  # a region of interest: not contiguous
        want = np.einsum("hwc,hwc->hw", s, s)
        assert np.array_equal(_bits(_squared_norms(s, s[:0])), _bits(want))


def test_pixel_boxes_are_the_extremes_of_the_projected_pixels():
    from legoeca.assemblers.scoring import _project, pixel_boxes
    from legoeca.assemblers.templates import Projection
    from legoeca.camera import Camera

    rng = np.random.default_rng(8)
    h, w = 60, 80
    proj = Projection.of(Camera((0.0, 0.0, 0.0), 100.0, width=w, height=h, elevation=31.0))
    points = rng.uniform(-40, 40, (200, 3))
    poses = np.column_stack([rng.integers(-30, 30, (900, 3)), rng.integers(0, 4, 900)])
    flat, _, _ = _project(points, poses.astype(np.int32), proj, (h + 2, w + 2))
    rows, cols = flat // (w + 2), flat % (w + 2)
    want = np.column_stack([rows.min(1), rows.max(1), cols.min(1), cols.max(1)])
    got = pixel_boxes(points, poses.astype(np.int32), proj, (h + 2, w + 2))
    assert np.array_equal(got, want)
    assert (want[:, 0] == 0).any() and ((want[:, 0] > 0) & (want[:, 1] < h + 1)).any()


@pytest.mark.slow
def test_kept_scores_equal_fresh_scores_along_real_steps(monkeypatch):
    """Scores kept from an earlier round of the greedy loop equal the scores computed afresh
    for the same candidate on the shape, depth map and table as they are now."""
    import legoeca.assemblers.default as default
    from legoeca.assemblers import DefaultAssembler, StepInput, StepPart
    from legoeca.assemblers.scoring import score_points
    from legoeca.manual import ManualConfig, generate_manual
    from legoeca.noise import NoiseConfig, apply_noise
    from legoeca.render import Renderer
    from legoeca.scene import step_images
    from legoeca.seeds import noise_rng

    counts = {"kept": 0, "checked": 0}
    plain = default.DefaultAssembler._candidates

    def candidates(self, ctx, shape, pid, table, depth, kept=None, group=None):
        old = kept.get(group) if kept is not None else None
        poses, scores = plain(self, ctx, shape, pid, table, depth, kept, group)
        if old is None:
            return poses, scores
        found, _ = old.lookup(poses)
        part = shape.catalog[pid]
        for yaw in part.distinct_yaws:
            sel = found & (poses[:, 3] == yaw)
            if sel.any():
                t, levels = self._template(part, yaw, ctx.step.camera)
                tol = self.config.depth_tol
                fresh = score_points(t.points, levels, poses[sel], table, depth, ctx.proj, tol)
                assert np.array_equal(fresh.view(np.uint32), scores[sel].view(np.uint32))
                counts["checked"] += int(sel.sum())
        counts["kept"] += 1
        return poses, scores

    monkeypatch.setattr(default.DefaultAssembler, "_candidates", candidates)
    m = generate_manual(11, ManualConfig(min_steps=5, max_steps=6))
    with Renderer(512, 512) as r:
        a = DefaultAssembler(renderer=r)
        for k, img in enumerate(step_images(m, r)):
            listed = tuple(StepPart(p.part_id, p.color) for p in m.steps[k].parts)
            image = apply_noise(img, noise_rng(11, k, 0), NoiseConfig())[0]
            a.assemble(StepInput(image, m.shape_before(k), listed, m.camera))
    assert counts["kept"] > 3 and counts["checked"] > 500

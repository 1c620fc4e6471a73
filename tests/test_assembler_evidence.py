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


def test_ground_fallback_sees_the_whole_table_as_placed_parts_left_it(monkeypatch):
    """The tables are computed where scoring reads them; the ground search (when lifting finds
    nothing) must still see every level of every pixel, explained pixels capped at 0, and the
    candidates must score as on a table computed whole beforehand."""
    import legoeca.assemblers.default as default
    from legoeca.assemblers import DefaultAssembler, StepInput, StepPart
    from legoeca.manual import ManualConfig, generate_manual
    from legoeca.render import Renderer
    from legoeca.scene import step_images

    none = (np.zeros((0, 4), np.int32), np.zeros(0, np.int64))
    monkeypatch.setattr(default, "connection_candidates", lambda *args: none)
    seen = []  # the evidence each ground search was given

    def ground(proj, evidence, *args):
        seen.append(evidence.copy())
        return default_ground(proj, evidence, *args)

    default_ground = default.ground_candidates
    monkeypatch.setattr(default, "ground_candidates", ground)
    m = generate_manual(3, ManualConfig(min_steps=4, max_steps=6))
    with Renderer(512, 512) as r:
        k = 2
        image = list(step_images(m, r))[k]
        listed = tuple(StepPart(p.part_id, p.color) for p in m.steps[k].parts)
        step = StepInput(image, m.shape_before(k), listed, m.camera)
        a = DefaultAssembler(renderer=r)
        pid, col = listed[0].part_id, listed[0].color
        runs = []
        for whole in (False, True):
            ctx = a._context(step)
            table = ctx.maps[col]
            if whole:
                table.full()
            hit = np.flatnonzero(ctx.ev.score_table(col).full().max(axis=0) > 0)[::3]
            table.explain(hit)
            runs.append(a._candidates(ctx, step.shape, pid, table, ctx.depth))
            assert (table.done == 1).all()
    got, want = runs
    assert len(want[0]) > 0 and len(seen) == 2 and (seen[0] > 0).any()
    assert np.array_equal(seen[0], seen[1])
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])

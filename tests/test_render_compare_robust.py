"""render-compare's robust features (benchmark/correctors/features.py): rgb is the pixels as
they were, robust moves less between drawing styles, and render-compare still corrects on a
manual drawn in the booklet style."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from test_correctors import PINNED, pinned_views
from test_styles import draw

from benchmark.correctors.base import CorrectorEnv, ViewPart
from benchmark.correctors.features import features, paper_of
from benchmark.correctors.render_compare import RenderCompareCorrector
from benchmark.errors import BenchError
from benchmark.registry import corrector_options
from legoeca.assembly import Assembly, Placement
from legoeca.labels import match_and_label
from legoeca.parts import default_catalog
from legoeca.render import Renderer
from legoeca.render.styles import PLAIN, get_style

BOOKLET = get_style("booklet")


@pytest.fixture(scope="module")
def drawn():
    _, (plain, styled) = draw((PLAIN, BOOKLET))
    return plain, styled


def test_rgb_features_are_the_pixels(drawn):
    plain, styled = drawn
    got = features(styled.color, "rgb", paper_of(styled.color))
    assert got.dtype == np.float32 and np.array_equal(got, styled.color.astype(np.float32))


def test_paper_is_found_and_balanced_to_white(drawn):
    plain, styled = drawn
    assert tuple(paper_of(styled.color)) == BOOKLET.paper
    assert tuple(paper_of(plain.color)) == (255, 255, 255)
    white = features(np.full((1, 1, 3), 255, np.uint8), "robust")
    paper = features(styled.color[:1, :1], "robust", paper_of(styled.color))
    assert np.allclose(paper, white, atol=1e-3)


def test_robust_chromaticity_ignores_shading(drawn):
    """Darkening every pixel by a fifth (another shading) moves the robust chromaticity far
    less than it moves the pixels."""
    plain, _ = drawn
    model = plain.masks >= 0
    shaded = (plain.color.astype(np.float32) * 0.8).astype(np.uint8)
    pixels = np.abs(features(plain.color, "rgb") - features(shaded, "rgb"))[model].mean()
    a, b = features(plain.color, "robust"), features(shaded, "robust")
    chroma = np.abs(a[..., :2] - b[..., :2])[model].mean()
    assert chroma < 0.25 * pixels, (chroma, pixels)


def test_robust_features_tell_poses_apart_better_across_styles(drawn):
    """The styled manual against the plain render of the same scene, relative to the plain
    render against itself shifted by 3 pixels (a wrong pose): smaller with robust features."""
    plain, styled = drawn
    model = plain.masks >= 0
    ratio = {}
    for compare in ("rgb", "robust"):
        a = features(plain.color, compare)
        b = features(styled.color, compare, paper_of(styled.color))
        same = ((a - b) ** 2).sum(-1)[model].mean()
        moved = ((a - np.roll(a, 3, axis=1)) ** 2).sum(-1)[model].mean()
        ratio[compare] = same / moved
    assert ratio["robust"] < 0.9 * ratio["rgb"], ratio


def test_render_compare_corrects_a_booklet_manual_without_breaking_parts():
    """On the pinned views drawn in booklet: the robust compare fixes wrong parts and breaks
    none of the assembler's correct ones; given the true poses it keeps them all."""
    catalog = default_catalog()
    records = json.loads(PINNED.read_text())
    with Renderer(512, 512) as renderer:
        views = [v for v, _ in pinned_views(renderer, catalog, BOOKLET)]
        env = CorrectorEnv(renderer, catalog, 512, {"compare": "robust"})
        corrector = RenderCompareCorrector(env)
        fixed = broken = kept = total = 0
        for record, view in zip(records, views, strict=True):
            placed = [Placement.from_dict(d) for d in record["truth"]]
            truth = placed[-len(view.parts) :]
            before = match_and_label(catalog, truth, [p.pose for p in view.parts])
            after = match_and_label(catalog, truth, [pose for _, pose in corrector.correct(view)])
            for b, a in zip(before, after, strict=True):
                fixed += b.status != "correct" and a.status == "correct"
                broken += b.status == "correct" and a.status != "correct"
            shape = Assembly.from_placements(placed[: -len(view.parts)], catalog, check=False)
            parts = tuple(ViewPart(t.part_id, t.color, t.pose) for t in truth)
            answer = corrector.correct(dataclasses.replace(view, shape=shape, parts=parts))
            right = match_and_label(catalog, truth, [pose for _, pose in answer])
            kept += sum(lab.status == "correct" for lab in right)
            total += len(truth)
    assert fixed >= 10 and broken == 0, (fixed, broken)
    assert kept == total


def test_compare_is_a_declared_option():
    assert corrector_options("render-compare", {"compare": "robust"}) == {"compare": "robust"}
    with pytest.raises(BenchError, match="compare"):
        corrector_options("render-compare", {"compare": "edges"})

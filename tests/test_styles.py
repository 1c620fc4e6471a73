"""Drawing styles: plain is the renderer's own bytes; booklet differs by a stated margin yet
shows the same parts (same silhouettes, each part still its own colour)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.manual import ManualConfig, generate_manual
from legoeca.render import Renderer
from legoeca.render.shading import LINE_GREY_ON_DARK
from legoeca.render.styles import PLAIN, STYLES, Style, get_style
from legoeca.scene import scene_items

BOOKLET = get_style("booklet")
#: mean |styled - plain| over the model's pixels, in grey levels (measured ~39 at 512 px)
MIN_MEAN_DIFFERENCE = 20.0
#: share of the model's pixels whose styled and plain silhouettes may disagree
SILHOUETTE_TOLERANCE = 0.01


def draw(styles: tuple[Style, ...]) -> tuple[list, list]:
    """The items of an 8-step manual (256 px) and its renders in each of ``styles``, in order,
    on one renderer."""
    manual = generate_manual(7, ManualConfig(min_steps=8, max_steps=8, image_size=256))
    items = scene_items(manual.placements)
    with Renderer(256, 256) as renderer:
        return items, [renderer.render(items, manual.camera, style=s) for s in styles]


@pytest.fixture(scope="module")
def drawn():
    items, (plain, styled, again, styled_again) = draw((PLAIN, BOOKLET, PLAIN, BOOKLET))
    return items, plain, styled, again, styled_again


def test_plain_is_the_renderers_own_bytes_and_styles_are_deterministic(drawn):
    _, plain, styled, again, styled_again = drawn
    assert np.array_equal(plain.color, again.color)  # a booklet pass left nothing behind
    assert np.array_equal(styled.color, styled_again.color)
    assert STYLES["plain"] is PLAIN


def test_style_changes_only_the_colour_output(drawn):
    _, plain, styled, _, _ = drawn
    assert np.array_equal(plain.masks, styled.masks)
    assert np.array_equal(plain.depth, styled.depth)


def test_booklet_differs_by_a_margin_but_shows_the_same_silhouettes(drawn):
    _, plain, styled, _, _ = drawn
    model = plain.masks >= 0
    diff = np.abs(plain.color.astype(int) - styled.color.astype(int)).mean(axis=-1)
    assert diff[model].mean() >= MIN_MEAN_DIFFERENCE
    # the silhouette read from each image itself: every pixel that is not paper
    fg_plain = (plain.color != 255).any(axis=-1)
    fg_styled = (styled.color != np.array(BOOKLET.paper)).any(axis=-1)
    assert (fg_plain ^ fg_styled).sum() <= SILHOUETTE_TOLERANCE * model.sum()
    assert (fg_styled == model).mean() >= 1 - SILHOUETTE_TOLERANCE


def test_booklet_keeps_each_part_its_own_colour(drawn):
    """Each part's most common colour off its lines is one of the booklet's flat bands of its
    own tinted colour, nearer to those than to any band of the scene's other colours."""
    items, plain, styled, _, _ = drawn
    palette = np.unique(np.array([it.color for it in items]), axis=0)
    tinted = np.minimum(palette * np.array(BOOKLET.tint), 1.0)
    light = BOOKLET.ambient + BOOKLET.diffuse * np.linspace(0.0, 1.0, BOOKLET.bands)
    bands = np.minimum(tinted[:, None, :] * light[None, :, None], 1.0) * 255  # (colours, bands, 3)
    greys = [BOOKLET.outline_grey, BOOKLET.crease_grey, LINE_GREY_ON_DARK]
    lines = {(int(g * 255 + 0.5),) * 3 for g in greys}
    checked = 0
    for i, item in enumerate(items):
        pixels = [tuple(p) for p in styled.color[plain.masks == i].tolist()]
        pixels = [p for p in pixels if p not in lines]
        if len(pixels) < 40:
            continue
        values, counts = np.unique(np.array(pixels), axis=0, return_counts=True)
        mode = values[np.argmax(counts)].astype(float)
        distance = np.linalg.norm(bands - mode, axis=-1).min(axis=1)
        assert distance.min() < 1.5, (i, mode)  # a flat band, up to rounding
        assert np.allclose(palette[np.argmin(distance)], item.color), (i, mode, item.color)
        checked += 1
    assert checked >= 5


def test_booklet_outlines_every_part_boundary(drawn):
    _, plain, styled, _, _ = drawn
    masks = plain.masks
    border = np.zeros(masks.shape, bool)  # pixels next to another part or the paper
    border[:, :-1] |= masks[:, :-1] != masks[:, 1:]
    border[:-1] |= masks[:-1] != masks[1:]
    border &= masks >= 0
    dark = styled.color.max(axis=-1) <= 0.45 * 255 + 1
    assert dark[border].mean() > 0.8  # outlines, 2 px, on the boundaries
    assert dark[masks >= 0].mean() < 0.6  # not a silhouette drawn black


def test_unknown_style_is_one_line():
    with pytest.raises(UserError, match="unknown style 'comic'; known styles: plain, booklet"):
        get_style("comic")
    result = CliRunner().invoke(
        main, ["render-manual", "--out", "unused", "--style", "comic", "--size", "64"]
    )
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        "Error: unknown style 'comic'; known styles: plain, booklet"
    ]


def test_render_manual_draws_the_style(tmp_path):
    result = CliRunner().invoke(
        main,
        ["render-manual", "--seed", "2", "--out", str(tmp_path), "--size", "64"]
        + ["--style", "booklet"],
    )
    assert result.exit_code == 0, result.output
    first = np.asarray(Image.open(sorted(tmp_path.glob("step_*.png"))[0]))
    assert tuple(first[0, 0]) == BOOKLET.paper

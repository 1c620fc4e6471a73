"""The renderer's own draw pass gives the very bytes of pyrender's segmentation pass."""

from __future__ import annotations

import numpy as np
import pytest

from legoeca.manual import ManualConfig, generate_manual
from legoeca.parts import default_catalog
from legoeca.render import Renderer, draw, styles
from legoeca.scene import scene_items

SIZE = 128


@pytest.fixture(scope="module")
def renderers():
    """(ours, pyrender's): the same renderer, once with `draw.install` and once without."""
    ours = Renderer(SIZE, SIZE)
    mp = pytest.MonkeyPatch()
    mp.setattr(draw, "install", lambda offscreen: None)
    try:
        theirs = Renderer(SIZE, SIZE)
    finally:
        mp.undo()
    yield ours, theirs
    ours.close()
    theirs.close()


def frames(renderer: Renderer, seed: int) -> list:
    """Every step's scene of one small manual, drawn whole, depth only, booklet and as crops."""
    cat = default_catalog()
    manual = generate_manual(
        seed, ManualConfig(image_size=SIZE, min_steps=6, max_steps=6, mean_steps=6.0)
    )
    out, placed = [], []
    for step in manual.steps:
        placed += step.parts
        items = scene_items(placed, cat)
        out.append(renderer.render(items, manual.camera))
        out.append(renderer.render(items, manual.camera, color=False, masks=False))
        out.append(renderer.render(items, manual.camera, style=styles.get_style("booklet")))
        for item in scene_items(step.parts, cat):
            out.append(renderer.render_part(item, manual.camera, crop=32, masks=True, depth=True))
    return out


@pytest.mark.parametrize("seed", [3, 11])
def test_frames_are_byte_identical_to_pyrenders_pass(renderers, seed: int) -> None:
    ours, theirs = renderers
    assert ours._offscreen._renderer._forward_pass.__func__ is draw.seg_pass
    assert "_pyrender_forward_pass" not in vars(theirs._offscreen._renderer)
    a, b = frames(ours, seed), frames(theirs, seed)
    assert len(a) == len(b) > 20
    for x, y in zip(a, b, strict=True):
        for name in ("color", "depth", "masks"):
            u, v = getattr(x, name), getattr(y, name)
            assert (u is None) == (v is None)
            if u is not None:
                assert u.dtype == v.dtype and np.array_equal(u, v), name
    assert any((f.masks is not None and (f.masks >= 1).any()) for f in a)  # several parts drawn


def test_draw_order_is_far_to_near_and_stable(renderers) -> None:
    """Nodes at one distance keep the items' order; farther nodes come first."""
    ours, _ = renderers
    cat = default_catalog()
    manual = generate_manual(
        5, ManualConfig(image_size=SIZE, min_steps=4, max_steps=4, mean_steps=4.0)
    )
    items = scene_items([p for s in manual.steps for p in s.parts], cat)
    seg_map, _, _ = ours._stage(items, manual.camera)
    scene = ours._scene
    order = draw.draw_order(scene, seg_map)
    assert {id(n) for n, _ in order} == {id(n) for n in seg_map}
    eye = scene.get_pose(scene.main_camera_node)[:3, 3]
    dist = [float(np.linalg.norm(p[:3, 3] - eye)) for _, p in order]
    assert dist == sorted(dist, reverse=True)
    item_rank = {id(n): k for k, n in enumerate(seg_map)}
    for (n1, _), (n2, _), d1, d2 in zip(order, order[1:], dist, dist[1:], strict=False):
        if d1 == d2:
            assert item_rank[id(n1)] < item_rank[id(n2)]


def test_parts_at_one_depth_show_the_first_item_whatever_the_scene_holds(renderers) -> None:
    """Two copies of one part at one pose tie in distance and in depth everywhere: the first
    item asked for shows, in both orders, whatever order pyrender's node set keeps."""
    ours, _ = renderers
    cat = default_catalog()
    manual = generate_manual(5, ManualConfig(image_size=SIZE, min_steps=4, max_steps=4))
    placed = manual.steps[0].parts[0]
    a = scene_items([placed], cat)[0]
    b = type(a)(a.mesh.copy(), a.transform, (0.1, 0.2, 0.9))  # another mesh, the same faces
    for pair in ([a, b], [b, a]):
        frame = ours.render(pair, manual.camera)
        assert (frame.masks == 0).sum() > 50 and not (frame.masks == 1).any()
        colour = ours.render(pair[:1], manual.camera).color
        assert np.array_equal(frame.color, colour)

"""Correctors: the registry finds them by name, module:attr and entry point; the baselines and
render-compare behave as documented."""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

import numpy as np
import pytest
from test_protocol import TINY, run

from benchmark import registry
from benchmark.correctors.base import CorrectorEnv, StepView, ViewPart
from benchmark.correctors.random_ import RandomCorrector
from benchmark.correctors.render_compare import BIG, Frame, RenderCompareCorrector
from benchmark.errors import BenchError
from benchmark.registry import build_corrector
from benchmark.sources import generated_manuals
from legoeca import plugins
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.camera import Camera
from legoeca.parts import default_catalog
from legoeca.render.renderer import Renderer
from legoeca.render.styles import PLAIN, Style
from legoeca.scene import scene_items


class Plugin:
    """A plug-in corrector class (built with the env)."""

    name = "plugin"
    needs: frozenset[str] = frozenset()

    def __init__(self, env: CorrectorEnv) -> None:
        self.env = env

    def correct(self, view):
        return [("correct", p.pose) for p in view.parts]


def env() -> CorrectorEnv:
    return CorrectorEnv(renderer=None, catalog=default_catalog(), image_size=64)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(BenchError) as err:
        plugins.find(registry.CORRECTORS, "nope")
    for name in ("identity", "random", "oracle", "render-compare"):
        assert name in str(err.value)


def test_builtins_and_module_attr_resolve():
    for name in ("identity", "random", "oracle"):
        assert build_corrector(name, env()).name == name
    assert build_corrector("test_correctors:Plugin", env()).name == "plugin"
    with pytest.raises(BenchError, match="no 'Nope'"):
        plugins.find(registry.CORRECTORS, "test_correctors:Nope")
    with pytest.raises(BenchError, match="cannot import"):
        plugins.find(registry.CORRECTORS, "no_such_module_xyz:Thing")


def test_entry_points_are_found(monkeypatch):
    ep = importlib.metadata.EntryPoint("mine", "test_correctors:Plugin", registry.CORRECTORS.group)

    def fake(group=None):
        return [ep] if group == registry.CORRECTORS.group else []

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)
    assert "mine" in plugins.known_names(registry.CORRECTORS)
    assert build_corrector("mine", env()).name == "plugin"
    assert ("mine", "plug-in test_correctors:Plugin") in registry.describe()


class Greedy(Plugin):
    """Asks for an input that does not exist (ground truth is not an optional input)."""

    needs = frozenset({"ground_truth"})


def test_unknown_optional_input_is_refused():
    with pytest.raises(BenchError, match="ground_truth"):
        build_corrector("test_correctors:Greedy", env())


def test_random_is_seeded():
    shape = Assembly(default_catalog())
    parts = tuple(ViewPart("3001", 4, Pose(i, 0, 0, 0)) for i in range(6))
    view = StepView("m", 0, np.zeros((4, 4, 3), np.uint8), None, shape, parts, 11)
    a = RandomCorrector().correct(view)
    b = RandomCorrector().correct(view)
    assert a == b
    assert {s for s, _ in a} - {"correct"}  # it does flag something


@pytest.mark.slow
def test_render_compare_fixes_and_keeps():
    manuals = generated_manuals(2, 9, TINY)
    _, df, m = run(manuals, "render-compare", p_wrong=0.5)
    cr, mpr = m["corrected"]["cr"], m["corrected"]["mpr"]
    assert cr is not None and cr >= 0.4, cr
    assert mpr is not None and mpr <= 0.15, mpr
    assert m["corrected"]["component_acc"] > m["assembler"]["component_acc"]
    # a moved part is reported with an error status, a kept one as correct
    moved = (
        df[["asm_x", "asm_y", "asm_z", "asm_yaw"]].to_numpy()
        != df[["cor_x", "cor_y", "cor_z", "cor_yaw"]].to_numpy()
    ).any(axis=1)
    assert (df.loc[~moved, "pred_status"] == "correct").all()


PINNED = Path(__file__).parent / "data" / "render_compare_pinned.json"


def _pose(v):
    return None if v is None else Pose.from_half(*v)


def pinned_views(renderer, catalog, style: Style = PLAIN) -> list[tuple[StepView, list]]:
    """The pinned StepViews, rebuilt the way the protocol builds them, with their decisions.

    Each record (written by ``perf/perf_render_compare.py --capture``) holds a real run's view:
    the camera, the true placements the clean manual image shows, the predicted shape and the
    default assembler's poses, and the decisions the original render-compare made on the views
    in this order (the sprite cache carries over from view to view, as in a run). ``style``
    draws the manual image in another style (the decisions are for ``plain``)."""
    out = []
    for rec in json.loads(PINNED.read_text()):
        cam = Camera.from_dict(rec["camera"])
        truth = [Placement.from_dict(d) for d in rec["truth"]]
        image = renderer.render(scene_items(truth, catalog), cam, style=style).color
        shape = Assembly(catalog)
        for part_id, color, pose in rec["shape"]:
            shape.add(Placement(part_id, _pose(pose), color), check=False)
        parts = tuple(ViewPart(pid, color, _pose(pose)) for pid, color, pose in rec["parts"])
        view = StepView(rec["manual"], rec["step"], image, cam, shape, parts, rec["seed"])
        out.append((view, [(s, _pose(p)) for s, p in rec["decisions"]]))
    return out


def test_the_cheap_pass_is_its_definition_row_by_row_in_any_order():
    """``_rough`` of each candidate is the sampled sum of (own - rest) error, BIG off the
    image, times the sample step, computed alone; and a row's score does not depend on the
    rows scored with it (the pass groups, splits and chunks rows as it likes)."""
    catalog = default_catalog()
    with Renderer(512, 512) as renderer:
        view = pinned_views(renderer, catalog)[0][0]
        corrector = RenderCompareCorrector(CorrectorEnv(renderer, catalog, 512))
        before = renderer.render(scene_items(view.shape.placements, catalog), view.camera)
        frame = Frame(
            view.manual_image.astype(np.float32),
            before.color.astype(np.float32),
            before.depth.astype(np.float32),
        )
        part = view.parts[0]
        key = (part.part_id, part.color, 1)
        rng = np.random.default_rng(4)
        plane = rng.integers(-70, 70, (3000, 3)) * (1, 0, 1)
        height = (0, 1, 0) * rng.integers(0, 40, (3000, 1))
        rows = np.column_stack([plane + height, np.ones(3000, np.int64)])
        rows = np.concatenate([rows, rows[:50]])  # repeats land on the same offset
        for samples in (None, 24):
            got = corrector._rough(view, key, rows, frame, samples)
            sprite = corrector.sprites.get(view.camera, key)
            step = max(1, sprite.size // (samples or corrector.config.sample_points))
            ys, xs = (v[::step] for v in sprite.pixels)
            px, _ = corrector.sprites.project(rows[:, :3] * np.array([10.0, 8.0, 10.0]))
            h, w = frame.error.shape
            cut = 0
            for r in range(0, len(rows), 97):
                rr = ys + int(np.rint(px[r, 1] - sprite.origin[1]))
                cc = xs + int(np.rint(px[r, 0] - sprite.origin[0]))
                inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                cut += not inside.all()
                rr, cc = rr[inside], cc[inside]
                own = ((frame.manual[rr, cc] - sprite.color[ys, xs][inside]) ** 2).sum(-1)
                want = (own - frame.error[rr, cc]).sum() + (~inside).sum() * float(BIG)
                assert got[r] == pytest.approx(want * step, rel=1e-5, abs=1e-3)
            assert 0 < cut < len(range(0, len(rows), 97))  # both kinds of rows were checked
            order = rng.permutation(len(rows))
            again = corrector._rough(view, key, rows[order], frame, samples)
            assert np.array_equal(again, got[order])
            head = corrector._rough(view, key, rows[:700], frame, samples)
            assert np.array_equal(head, got[:700])


def test_render_compare_decisions_are_pinned():
    """Speed-ups of render-compare are exact: the same views give the same decisions."""
    catalog = default_catalog()
    with Renderer(512, 512) as renderer:
        views = pinned_views(renderer, catalog)
        corrector = RenderCompareCorrector(CorrectorEnv(renderer, catalog, 512))
        got = [corrector.correct(view) for view, _ in views]
    want = [decisions for _, decisions in views]
    assert got == want
    # the pinned steps exercise both answers: parts kept and parts moved
    pairs = [
        (part.pose, pose)
        for view, decisions in views
        for part, (_, pose) in zip(view.parts, decisions, strict=True)
    ]
    assert any(a == b for a, b in pairs) and any(a != b for a, b in pairs)

"""Correctors: the registry finds them by name, module:attr and entry point; the baselines and
render-compare behave as documented."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest
from test_protocol import TINY, run

from benchmark import registry
from benchmark.correctors.base import CorrectorEnv, StepView, ViewPart
from benchmark.correctors.random_ import RandomCorrector
from benchmark.errors import BenchError
from benchmark.registry import build_corrector
from benchmark.sources import generated_manuals
from legoeca import plugins
from legoeca.assembly import Assembly, Pose
from legoeca.parts import default_catalog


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

"""legoeca.plugins: one loader and one calling convention, so an assembler that works in
`legoeca generate` works in `legoeca-bench` (tested with the same specs in both)."""

from __future__ import annotations

import importlib.metadata

import pytest

from benchmark.config import BenchConfig
from benchmark.errors import BenchError
from benchmark.registry import CORRECTORS
from benchmark.runner import run_benchmark, run_metrics
from benchmark.sources import generated_manuals
from legoeca import plugins
from legoeca.assembly import Pose
from legoeca.errors import UserError
from legoeca.genconfig import GenerateConfig
from legoeca.manual import ManualConfig
from legoeca.manual_records import generate_manual_records
from legoeca.noise import NoiseConfig
from legoeca.parts import default_catalog
from legoeca.plugins import ASSEMBLERS, PluginEnv


class EnvAssembler:
    """Test-only assembler built with the env: puts each part on the first free stud."""

    name = "env-assembler"

    def __init__(self, env: PluginEnv | None) -> None:
        self.env = env
        self.calls = 0

    def assemble(self, step):
        assert self.env is None or self.env.renderer is not None
        self.calls += 1
        free = step.shape.free_studs()
        if len(free) == 0:
            return [Pose(0, 0, 0, 0) for _ in step.parts]
        s = free[0]
        return [Pose.from_half(int(s[0]), int(s[1]), int(s[2]), 0) for _ in step.parts]


def make_assembler(env: PluginEnv) -> EnvAssembler:
    """A factory function (the other form of factory(env))."""
    return EnvAssembler(env)


READY = EnvAssembler(None)  # a ready instance


class Holder:
    class Nested(EnvAssembler):
        """Reached through a dotted attr."""


SPECS = [
    "test_plugins:EnvAssembler",
    "test_plugins:make_assembler",
    "test_plugins:READY",
    "test_plugins:Holder.Nested",
]
TINY = ManualConfig(min_steps=3, max_steps=3, mean_steps=3, image_size=64)


@pytest.mark.slow
@pytest.mark.parametrize("spec", SPECS)
def test_same_assembler_spec_works_in_generate_and_bench(spec):
    config = GenerateConfig(
        manuals=1,
        seed=4,
        assembler=spec,
        noise=NoiseConfig(copies_min=1, copies_max=1),
        manual=TINY,
        part_crop=16,
    )
    rec = generate_manual_records(config, 0)
    assert rec.steps and all(s.examples for s in rec.steps)
    bench = BenchConfig("identity", assembler=spec, image_size=64, points_per_part=5, seed=4)
    results = run_benchmark(generated_manuals(1, 4, TINY), bench, progress=False)
    df, _ = run_metrics(results)
    # both used this assembler: on the empty shape of step 0 it answers the origin
    assert [p.predicted for p in rec.steps[0].examples[0].parts] == [Pose(0, 0, 0, 0)]
    first = df[df.step == 0]
    assert (first[["asm_x", "asm_y", "asm_z", "asm_yaw"]].to_numpy() == 0).all()
    assert (first[["alone_x", "alone_y", "alone_z", "alone_yaw"]].to_numpy() == 0).all()


def test_factories_get_one_env():
    env = PluginEnv(renderer=object(), catalog=default_catalog(), image_size=32)
    for spec in SPECS[:2]:
        built = plugins.build(ASSEMBLERS, spec, env)
        assert isinstance(built, EnvAssembler) and built.env is env
    assert plugins.build(ASSEMBLERS, "test_plugins:READY", env) is READY
    assert plugins.build(ASSEMBLERS, EnvAssembler, env).env is env  # an object, not a spec


def test_default_assembler_is_built_in():
    env = PluginEnv(renderer=None, catalog=default_catalog(), image_size=32)
    built = plugins.build(ASSEMBLERS, "default", env)
    assert built.name == "default"
    assert plugins.known_names(ASSEMBLERS)[0] == "default"


def test_entry_points_of_both_kinds(monkeypatch):
    eps = {
        ASSEMBLERS.group: [
            importlib.metadata.EntryPoint("mine", "test_plugins:EnvAssembler", ASSEMBLERS.group)
        ],
        CORRECTORS.group: [
            importlib.metadata.EntryPoint(
                "mine", "benchmark.correctors.identity:IdentityCorrector", CORRECTORS.group
            )
        ],
    }
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: eps.get(group, []))
    env = PluginEnv(renderer=None, catalog=default_catalog(), image_size=32)
    assert isinstance(plugins.build(ASSEMBLERS, "mine", env), EnvAssembler)
    assert plugins.build(CORRECTORS, "mine", env).name == "identity"
    assert "mine" in plugins.known_names(ASSEMBLERS)


class NoMethod:
    def __init__(self, env) -> None:
        pass


class Broken:
    def __init__(self) -> None:  # does not take the env
        pass

    def assemble(self, step):
        return []


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("nope", "unknown --assembler 'nope'; known: default"),
        ("no_such_module_xyz:X", "cannot import 'no_such_module_xyz'"),
        ("test_plugins:Missing", "test_plugins has no 'Missing'"),
        ("test_plugins:NoMethod", "has no assemble() method"),
        ("test_plugins:Broken", "factory(env) failed (TypeError"),
        ("test_plugins:SPECS", "neither a factory nor an instance"),
    ],
)
def test_failures_are_one_line_user_errors(spec, message):
    env = PluginEnv(renderer=None, catalog=default_catalog(), image_size=32)
    with pytest.raises(UserError) as err:
        plugins.build(ASSEMBLERS, spec, env)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_corrector_failures_are_bench_errors():
    env = PluginEnv(renderer=None, catalog=default_catalog(), image_size=32)
    with pytest.raises(BenchError, match="unknown corrector 'nope'"):
        plugins.build(CORRECTORS, "nope", env)

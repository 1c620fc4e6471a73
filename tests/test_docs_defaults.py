"""The defaults the docs state are the ones the code uses (read from the code, so a change of
default that forgets the docs fails here). Documented defaults are marked lines such as
`Default noise (dataset): gaussian, sigma uniform in 100–180 grey levels`."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import click
import pytest

from benchmark.cli import main as bench_main
from benchmark.config import BenchConfig
from benchmark.tracks import TRACKS
from legoeca.cli import main as legoeca_main
from legoeca.genconfig import GenerateConfig
from legoeca.noise import DEFAULT_COPIES, DEFAULT_SIGMA, NoiseConfig

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
NUMBER = r"-?\d+(?:\.\d+)?"
NOISE = re.compile(
    r"Default noise \((?P<scope>\w+)\): (?P<model>[\w-]+), sigma "
    rf"(?:uniform in (?P<lo>{NUMBER})\s*[–-]\s*(?P<hi>{NUMBER})|one of (?P<levels>[\d./]+)"
    rf"|fixed at (?P<fixed>{NUMBER}))"
    rf"(?:, mean (?P<mean>{NUMBER}))? grey levels(?P<manual>, drawn once per manual)?"
)
COPIES = re.compile(r"Default copies \((?P<scope>\w+)\): (?P<lo>\d+)\s*[–-]\s*(?P<hi>\d+) noisy")
# Where each documented default must appear at least once.
REQUIRED = {
    ("noise", "dataset"): {
        "README.md",
        "docs/models/default-assembler.md",
        "docs/guide/generate.md",
    },
    ("noise", "benchmark"): {"README.md", "docs/reference/protocol.md"},
    ("noise", "unseen"): {"docs/reference/protocol.md"},
    ("copies", "dataset"): {"README.md", "docs/guide/generate.md"},
}


def _option_default(group: click.Group, command: str, name: str):
    (param,) = [p for p in group.commands[command].params if p.name == name]
    return param.default


def code_noise() -> dict[str, NoiseConfig]:
    """The default noise of each scope, as the code has it (CLI option and config agree; the
    benchmark's is its track's: `benchmark` for eca and style, `unseen` for unseen)."""
    dataset = NoiseConfig.parse(_option_default(legoeca_main, "generate", "noise_text"))
    assert dataset == GenerateConfig().noise, "legoeca generate --noise default != GenerateConfig"
    assert _option_default(bench_main, "run", "noise") is None, "--noise default: the track's"
    assert _field_default(BenchConfig, "noise") is None, "BenchConfig.noise default: the track's"
    track_noise = {t: _as_noise(BenchConfig("identity", track=t).noise) for t in TRACKS}
    assert track_noise["style"] == track_noise["eca"], "style draws eca's manuals at eca's noise"
    return {"dataset": dataset, "benchmark": track_noise["eca"], "unseen": track_noise["unseen"]}


def _field_default(cls, name: str):
    (f,) = [f for f in dataclasses.fields(cls) if f.name == name]
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _as_noise(value) -> NoiseConfig:
    return value if isinstance(value, NoiseConfig) else NoiseConfig.parse(value)


def _summary(model, lo, hi, levels, mean, per="step") -> tuple:
    """A noise distribution as comparable numbers: (model, uniform range or levels, mean, per)."""
    shape = ("levels", *map(float, levels)) if levels else ("uniform", float(lo), float(hi))
    return (model, shape, float(mean), per)


def _marked_noise(m: re.Match) -> tuple:
    """The noise distribution a matched marker line states."""
    levels = m["levels"].split("/") if m["levels"] else None
    lo, hi = (m["fixed"], m["fixed"]) if m["fixed"] else (m["lo"], m["hi"])
    return _summary(m["model"], lo, hi, levels, m["mean"] or 0, "manual" if m["manual"] else "step")


def documented() -> list[tuple[str, str, str, tuple]]:
    """(file, kind, scope, value) of every marked default in README.md and the docs pages."""
    found = []
    for path in DOCS:
        text, name = path.read_text(), path.relative_to(ROOT).as_posix()
        for m in NOISE.finditer(text):
            found.append((name, "noise", m["scope"], _marked_noise(m)))
        for m in COPIES.finditer(text):
            found.append((name, "copies", m["scope"], (int(m["lo"]), int(m["hi"]))))
    return found


def test_the_dataset_default_is_the_noise_modules():
    noise = code_noise()["dataset"]
    assert (noise.sigma_min, noise.sigma_max) == DEFAULT_SIGMA
    assert (noise.copies_min, noise.copies_max) == DEFAULT_COPIES


def test_every_documented_default_is_the_codes():
    noise = code_noise()
    expected = {
        **{
            ("noise", scope): _summary(c.model, c.sigma_min, c.sigma_max, c.levels, c.mean, c.per)
            for scope, c in noise.items()
        },
        ("copies", "dataset"): (noise["dataset"].copies_min, noise["dataset"].copies_max),
    }
    found = documented()
    for file, kind, scope, value in found:
        assert (kind, scope) in expected, f"{file}: unknown default scope {kind} ({scope})"
        assert value == expected[kind, scope], (
            f"{file} documents default {kind} ({scope}) {value}, code has {expected[kind, scope]}"
        )
    for (kind, scope), files in REQUIRED.items():
        missing = files - {f for f, k, s, _ in found if (k, s) == (kind, scope)}
        assert not missing, f"default {kind} ({scope}) is not stated in {sorted(missing)}"


@pytest.mark.parametrize(
    "line, value",
    [
        (
            "Default noise (dataset): gaussian, sigma uniform in 10-80 grey levels",
            ("gaussian", ("uniform", 10.0, 80.0), 0.0, "step"),
        ),
        (
            "Default noise (benchmark): scanet-uint8, sigma one of 20/40 grey levels",
            ("scanet-uint8", ("levels", 20.0, 40.0), 0.0, "step"),
        ),
        (
            "Default noise (benchmark): gaussian, sigma fixed at 25 grey levels",
            ("gaussian", ("uniform", 25.0, 25.0), 0.0, "step"),
        ),
        (
            "Default noise (dataset): gaussian, sigma uniform in 1.5–2, mean -3 grey levels",
            ("gaussian", ("uniform", 1.5, 2.0), -3.0, "step"),
        ),
        (
            "Default noise (benchmark): gaussian, sigma uniform in 0–90 grey levels, drawn once "
            "per manual",
            ("gaussian", ("uniform", 0.0, 90.0), 0.0, "manual"),
        ),
    ],
)
def test_the_marker_reads_what_it_says(line, value):
    assert _marked_noise(NOISE.search(line)) == value

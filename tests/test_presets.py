"""`legoeca generate --preset paper`: the preset's manuals and noise unless given, its
projection printed before the run, and clean errors."""

from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner
from test_generate import ASSEMBLER

from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.noise import NoiseConfig
from legoeca.presets import PRESETS, Preset, get_preset

TINY = ["--steps", "3-4", "--image-size", "64", "--part-crop", "32", "--workers", "1"]


def test_the_paper_preset_aims_at_the_paper_count():
    p = get_preset("paper")
    assert p.manuals == 1429
    noise = NoiseConfig.parse(p.noise)  # a valid --noise text
    assert noise.copies_max > NoiseConfig().copies_max  # more copies than the default
    per_manual = p.target_examples / p.manuals
    assert abs(p.examples_per_manual - per_manual) <= 0.1 * per_manual  # within 10 %


def test_projection_is_the_rates_times_the_run():
    p = Preset("x", 100, "gaussian", 1000, 10.0, 36.0, 2**20)
    line = p.projection(manuals=200, workers=2)
    # 200 manuals x 36 s / 2 workers = 1 h; 2000 examples x 1 MiB = 1.95 GiB
    assert "200 manuals" in line and "about 2,000 examples" in line
    assert "projected 1.00 h with 2 workers" in line and "1.95 GiB" in line


# the paper preset's rates when this test was written, fixed here so the expected lines stay
PAPER_RATES = Preset("paper", 1429, "gaussian", 120_000, 84.3, 12.4, 26_500.0)


@pytest.mark.parametrize(
    "manuals, expected",
    [
        (1, "1 manual, about 84 examples; projected 12.4 s with 2 workers and 2.13 MiB"),
        (2, "2 manuals, about 169 examples; projected 12.4 s with 2 workers and 4.26 MiB"),
        (
            1429,
            "1,429 manuals, about 120,000 examples; projected 2.46 h with 2 workers and 2.97 GiB",
        ),
    ],
)
def test_projection_line_is_readable_at_every_size(manuals, expected):
    # 1 manual keeps one worker busy (12.4 s), 2 keep two; no number rounds to zero
    line = PAPER_RATES.projection(manuals=manuals, workers=2)
    assert line.startswith(f"preset paper: {expected} on disk"), line


def test_projection_counts_only_the_busy_workers():
    # 8 manuals in one shard: one worker makes them all (8 x 12.4 s = 1.65 min)
    assert "projected 1.65 min with 2 workers" in PAPER_RATES.projection(8, 2, shards=1)
    assert "projected 49.6 s with 2 workers" in PAPER_RATES.projection(8, 2, shards=8)


@pytest.mark.parametrize("manuals", [1, 2, 1429])
def test_the_paper_preset_projects_no_zero(manuals):
    line = get_preset("paper").projection(manuals=manuals, workers=2)
    numbers = re.findall(r"about ([\d,.]+) examples; projected ([\d.]+) .* and ([\d.]+) ", line)
    assert numbers and all(float(n.replace(",", "")) > 0 for n in numbers[0]), line


def test_unknown_preset_is_a_user_error():
    with pytest.raises(UserError, match="--preset 'huge'.*paper"):
        get_preset("huge")
    result = CliRunner().invoke(main, ["generate", "--preset", "huge", "--out", "x"])
    assert result.exit_code == 2 and "Invalid value for '--preset'" in result.output


@pytest.mark.slow
def test_preset_sets_noise_and_prints_projection_first(tmp_path):
    out = tmp_path / "ds"
    args = ["generate", "--preset", "paper", "--manuals", "1", "--out", str(out)]
    result = CliRunner().invoke(main, [*args, "--assembler", ASSEMBLER, "--no-progress", *TINY])
    assert result.exit_code == 0, result.output
    first = result.output.splitlines()[0]
    assert first.startswith("preset paper: 1 manual,") and "projected" in first
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["manuals"] == 1  # given on the command line: it wins
    assert NoiseConfig.from_dict(config["noise"]) == NoiseConfig.parse(PRESETS["paper"].noise)


def test_noise_given_with_a_preset_wins(tmp_path):
    out = tmp_path / "ds"
    args = ["generate", "--preset", "paper", "--manuals", "1", "--out", str(out)]
    args += ["--noise", "gaussian:copies=1", "--assembler", ASSEMBLER, "--no-progress", *TINY]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert NoiseConfig.from_dict(config["noise"]).copies_max == 1

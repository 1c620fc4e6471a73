"""Tracks (`legoeca-bench run MODEL --track NAME`): eca is today's run byte for byte, every
track is deterministic per seed, unseen draws its own manuals, style draws them differently."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from test_bench_cli import TINY_RUN

from benchmark.cli import main
from benchmark.config import BenchConfig
from benchmark.errors import BenchError
from benchmark.runfolder import run_manuals
from benchmark.runner import results_table, run_benchmark
from benchmark.setwise import manual_noises
from benchmark.tracks import DEFAULT_NOISE, TRACKS, UNSEEN_CONFIG, UNSEEN_NOISE, get_track
from legoeca.manual import KIND_WEIGHTS, Manual, ManualConfig, generate_manual
from legoeca.noise import NoiseConfig
from legoeca.parts import default_catalog
from legoeca.render.styles import get_style

#: test_bench_cli's tiny run cut to one manual, no pictures, the corrector in this process
ONE_MANUAL = [*TINY_RUN, "--manuals", "1", "--pictures", "0", "--isolation", "in-process"]
#: sha256 of per_part.csv of `legoeca-bench run identity` + ONE_MANUAL at commit 6f7acb9,
#: before tracks existed (its default noise was gaussian:sigma=40)
PER_PART_BEFORE_TRACKS = "2fe05c7e7acaa7975ba94676f6bde45df7aaaba62af11c8d4ebaedf837ef65de"
RARE_KINDS = ("tile", "round", "jumper", "corner")


@pytest.mark.slow
def test_eca_with_todays_noise_is_todays_default_run(tmp_path):
    args = ["run", "identity", "--track", "eca", "--noise", "gaussian:sigma=40"]
    result = CliRunner().invoke(main, [*args, "--out", str(tmp_path), *ONE_MANUAL])
    assert result.exit_code == 0, result.output
    digest = hashlib.sha256((tmp_path / "per_part.csv").read_bytes()).hexdigest()
    assert digest == PER_PART_BEFORE_TRACKS
    assert json.loads((tmp_path / "results.json").read_text())["config"]["track"] == "eca"
    assert result.output.splitlines()[0].startswith("legoeca-bench: identity on track eca, ")
    assert "track eca" in (tmp_path / "report.html").read_text()
    scored = CliRunner().invoke(main, ["score", str(tmp_path / "per_part.csv")])
    assert scored.output.splitlines()[0] == result.output.splitlines()[0]


def test_unknown_track_is_one_line(tmp_path):
    result = CliRunner().invoke(
        main, ["run", "identity", "--track", "nope", "--out", str(tmp_path)]
    )
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        "Error: unknown track 'nope'; known tracks: eca, style, unseen"
    ]
    with pytest.raises(BenchError, match="known tracks: eca, style, unseen"):
        BenchConfig(corrector="identity", track="nope")


def test_unseen_reads_no_dataset(tmp_path):
    result = CliRunner().invoke(
        main, ["run", "identity", "--track", "unseen", "--data", str(tmp_path)]
    )
    assert result.exit_code == 2
    assert result.output.strip() == (
        "Error: --track unseen generates its own manuals; --data does not apply"
    )


class StyledViewCheck:
    """A plug-in corrector that fails the run unless its manual image is drawn in booklet."""

    name = "styled-view-check"
    needs = frozenset()

    def __init__(self, env) -> None:
        self.paper = np.array(get_style("booklet").paper, np.uint8)

    def correct(self, view):
        assert np.array_equal(view.manual_image[0, 0], self.paper), view.manual_image[0, 0]
        return [("correct", p.pose) for p in view.parts]


def _table(track: str, corrector: str = "identity"):
    spec = get_track(track)
    manuals = spec.generated(1, 3, spec.generator_config(2, 2))
    config = BenchConfig(
        corrector=corrector,
        track=track,
        image_size=96,
        points_per_part=8,
        seed=3,
        isolation="in-process",
    )
    return manuals, results_table(run_benchmark(manuals, config, progress=False))


@pytest.mark.parametrize("track", ["unseen", "style"])
def test_each_track_is_deterministic_per_seed(track):
    manuals, first = _table(track)
    _, second = _table(track)
    assert first.equals(second)
    assert len(first) == sum(len(s.parts) for s in manuals[0].steps)


def test_style_track_shows_the_corrector_the_styled_manual():
    _table("style", "test_tracks:StyledViewCheck")  # its assertion would fail the run
    with pytest.raises(AssertionError):
        _table("eca", "test_tracks:StyledViewCheck")


def test_unseen_manuals_come_from_their_own_generator_configuration():
    unseen = get_track("unseen")
    manuals = unseen.generated(2, 0, unseen.generator_config(6, 6))
    eca = get_track("eca").generated(2, 0, get_track("eca").generator_config(6, 6))
    assert {m.seed for m in manuals}.isdisjoint(m.seed for m in eca)
    assert all(m.config.kind_weights == UNSEEN_CONFIG.kind_weights for m in manuals)
    assert all(m.camera.elevation == UNSEEN_CONFIG.elevation for m in manuals)
    # no dataset default uses these values
    default = ManualConfig()
    for key in (
        "parts_per_step",
        "elevation",
        "azimuth",
        "kind_weights",
        "mean_steps",
        "max_steps",
    ):
        assert getattr(UNSEEN_CONFIG, key) != getattr(default, key), key
    # the kinds rare in training are common here
    catalog = default_catalog()
    kinds = [catalog[p.part_id].spec.kind for m in manuals for p in m.placements[1:]]
    rare = sum(k in RARE_KINDS for k in kinds) / len(kinds)
    assert sum(KIND_WEIGHTS[k] for k in RARE_KINDS) == pytest.approx(0.20)
    assert rare > 0.35, kinds


def test_the_report_rebuilds_a_tracks_manuals():
    unseen = get_track("unseen")
    made = unseen.generated(2, 5, unseen.generator_config(3, 3))
    config = {
        "track": "unseen",
        "seed": 5,
        "source": {"generated": 2, "manual_config": {"min_steps": 3, "max_steps": 3}},
    }
    assert [m.to_json() for m in run_manuals(config)] == [m.to_json() for m in made]
    del config["track"]  # a run from before tracks: eca
    assert [m.seed for m in run_manuals(config)] == [
        m.seed for m in get_track("eca").generated(2, 5, ManualConfig(3, 3))
    ]


def test_kind_weights_round_trip_and_stay_out_of_default_json():
    assert "kind_weights" not in ManualConfig().to_dict()
    manual = generate_manual(11, ManualConfig(3, 3, kind_weights=UNSEEN_CONFIG.kind_weights))
    again = Manual.from_json(manual.to_json())
    assert again.config == manual.config and again.to_json() == manual.to_json()
    with pytest.raises(ValueError, match="kind_weights"):
        ManualConfig(kind_weights=(("wheel", 1.0),))


def test_list_shows_the_tracks():
    lines = CliRunner().invoke(main, ["list"]).output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("tracks "))
    assert [line.split()[0] for line in lines[start + 1 :]] == list(TRACKS)
    assert all(
        f"(default noise {t.noise})" in line
        for t, line in zip(TRACKS.values(), lines[start + 1 :], strict=True)
    )


def test_style_runs_the_eca_manuals():
    """The style track changes the drawing only (test_style_track_shows_the_corrector_...)."""
    eca, style = get_track("eca"), get_track("style")
    made = [t.generated(2, 4, t.generator_config(2, 3)) for t in (eca, style)]
    assert [m.to_json() for m in made[0]] == [m.to_json() for m in made[1]]


def test_each_track_runs_at_its_own_calibrated_noise_unless_told():
    assert BenchConfig("identity").noise == DEFAULT_NOISE == get_track("eca").noise
    assert BenchConfig("identity", track="style").noise == DEFAULT_NOISE
    assert BenchConfig("identity", track="unseen").noise == UNSEEN_NOISE
    told = BenchConfig("identity", track="unseen", noise="gaussian:sigma=3")
    assert told.noise == "gaussian:sigma=3"


def _one_manual_table(noise: str):
    spec = get_track("eca")
    manuals = spec.generated(1, 3, spec.generator_config(4, 4))
    config = BenchConfig(
        corrector="identity",
        noise=noise,
        image_size=96,
        points_per_part=8,
        seed=3,
        isolation="in-process",
    )
    results = run_benchmark(manuals, config, progress=False)
    assert results[0].noise_sigma == manual_noises(noise, 3, [manuals[0].seed])[0].fixed_sigma
    return manuals, results_table(results)


def test_per_manual_noise_draws_one_sigma_for_all_of_a_manuals_steps():
    """`per=manual`: the run equals a run whose sigma is fixed at the manual's one draw."""
    noise = "gaussian:sigma=0/250,per=manual"
    manuals, table = _one_manual_table(noise)
    (drawn,) = manual_noises(noise, 3, [manuals[0].seed])
    sigma = drawn.sigma_min
    _, fixed = _one_manual_table(f"gaussian:sigma={sigma:g}")
    assert table.equals(fixed)
    _, other = _one_manual_table(f"gaussian:sigma={250 - sigma:g}")
    assert not table.equals(other)  # the level matters, so the equality above is no accident


def test_per_manual_sigmas_are_stratified_over_the_run_and_ignore_its_order():
    seeds = list(range(2**40, 2**40 + 41))
    levels = manual_noises("gaussian:sigma=0/250,per=manual", 3, seeds)
    counts = sorted(sum(n.sigma_min == v for n in levels) for v in (0.0, 250.0))
    assert counts == [20, 21]  # a share to within one, not a binomial share
    assert manual_noises("gaussian:sigma=0/250,per=manual", 4, seeds) != levels  # run seed
    shuffled = seeds[::-1]
    again = manual_noises("gaussian:sigma=0/250,per=manual", 3, shuffled)
    assert dict(zip(shuffled, again, strict=True)) == dict(zip(seeds, levels, strict=True))
    spread = sorted(n.sigma_min for n in manual_noises("gaussian:sigma=0-90,per=manual", 3, seeds))
    assert all(
        90 * r / 41 <= s < 90 * (r + 1) / 41 for r, s in enumerate(spread)
    )  # one per stratum
    assert all(n.per == "step" and n.levels is None for n in levels)
    plain = manual_noises("gaussian:sigma=0-90", 3, seeds)
    assert plain == [NoiseConfig(sigma_min=0, sigma_max=90)] * len(seeds)  # per step: as given


def test_per_manual_csv_and_report_show_each_manuals_sigma(tmp_path):
    noise = "gaussian:sigma=0/250,per=manual"
    args = ["run", "identity", "--noise", noise, "--out", str(tmp_path), *ONE_MANUAL]
    args += ["--manuals", "2"]  # the last one counts
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    table = pd.read_csv(tmp_path / "per_manual.csv", dtype={"manual": str})
    seeds = [int(m) for m in table["manual"]]
    drawn = [n.sigma_min for n in manual_noises(noise, 1, seeds)]
    assert table["noise_sigma"].tolist() == drawn and sorted(drawn) == [0.0, 250.0]
    report = CliRunner().invoke(main, ["report", str(tmp_path), "--out", str(tmp_path / "r.html")])
    assert report.exit_code == 0, report.output
    assert "noise σ" in (tmp_path / "r.html").read_text()

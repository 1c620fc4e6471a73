"""The benchmark's tracks: named test settings, each with the same metrics, seal and outputs
(docs/reference/tracks.md).

A track says which manuals a run generates (the generator configuration and the seed range of
:func:`legoeca.seeds.bench_manual_seeds`) and how their images are drawn (a drawing style of
:mod:`legoeca.render.styles`). The corrector's own tools never change with the track.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from benchmark.errors import BenchError
from legoeca.manual import Manual, ManualConfig
from legoeca.render.styles import Style, get_style
from legoeca.seeds import BENCH_SEED_BASE, UNSEEN_SEED_BASE

DEFAULT_TRACK = "eca"  # the test setting of a run when none is named
#: The default noise of the `eca` and `style` tracks, calibrated so that the assembler-alone
#: row lands on the paper's MEPNet row (docs/reference/protocol.md, "Calibration";
#: `perf/calibrate_noise.py`); each track declares its own (:attr:`Track.noise`).
#: It is lower than the dataset's default on purpose: the two answer different questions.
DEFAULT_NOISE = "gaussian:sigma=0/250,per=manual"
#: The `unseen` track's noise, calibrated with its generator configuration on the paper's
#: Synthetic-LEGO row (docs/reference/tracks.md, "unseen").
UNSEEN_NOISE = "gaussian:sigma=45"

#: The `unseen` track's generator configuration: no dataset default uses any of these values
#: (docs/reference/tracks.md, "unseen"; calibrated on development seeds). Every kind about
#: equally likely, so the kinds that are rare in training (tile, round, jumper, corner: 23 % of
#: the parts drawn) make 60 % of them; smaller steps, up to six parts (mean 2.2, against 3.14);
#: much larger models, 60 steps on average and up to 70 (against 27, up to 45); the camera from
#: the other front corner (azimuth 135, against 225) and lower (elevation 15, against 30).
UNSEEN_CONFIG = ManualConfig(
    parts_per_step=(0.35, 0.35, 0.15, 0.08, 0.04, 0.03),
    elevation=15.0,
    mean_steps=60.0,
    max_steps=70,
    azimuth=135.0,
    kind_weights=(
        ("brick", 0.14),
        ("plate", 0.14),
        ("tile", 0.14),
        ("slope", 0.14),
        ("round", 0.16),
        ("jumper", 0.14),
        ("corner", 0.14),
    ),
)


@dataclass(frozen=True)
class Track:
    """One test setting: where its generated manuals come from and how they are drawn."""

    name: str
    summary: str
    #: first seed of run seed 0's generated manuals (:func:`legoeca.seeds.bench_manual_seeds`)
    seed_base: int = BENCH_SEED_BASE
    #: the generator configuration of its generated manuals (``--min/--max-steps`` override)
    manual_config: ManualConfig = field(default_factory=ManualConfig)
    #: the drawing style of the manual images (:func:`legoeca.render.styles.get_style`)
    style: str = "plain"
    #: whether the manuals of a dataset (``--data``) may be run on this track
    datasets: bool = True
    #: the assembler's noise when ``--noise`` is not given, calibrated for this track
    noise: str = DEFAULT_NOISE

    def drawing(self) -> Style:
        """The drawing style of the track's manual images."""
        return get_style(self.style)

    def generator_config(self, min_steps: int | None, max_steps: int | None) -> ManualConfig:
        """The track's generator configuration with the step range a run asked for."""
        base = self.manual_config
        lo = base.min_steps if min_steps is None else min_steps
        hi = max(base.max_steps, lo) if max_steps is None else max_steps
        try:
            return dataclasses.replace(base, min_steps=lo, max_steps=hi)
        except ValueError as exc:
            raise BenchError(f"--min-steps/--max-steps: {exc}") from None

    def generated(self, n: int, seed: int, config: ManualConfig, workers: int = 1) -> list[Manual]:
        """The track's ``n`` generated manuals of run seed ``seed``, drawn with ``config`` (on
        ``workers`` processes: the same manuals)."""
        from benchmark.sources import generated_manuals

        return generated_manuals(n, seed, config, self.seed_base, workers)


TRACKS = {
    t.name: t
    for t in (
        Track("eca", "LEGO-ECA's test setting: default generator, plain drawing"),
        Track(
            "unseen",
            "manuals of a generator configuration no dataset uses (the paper's Synthetic-LEGO "
            "row): rare parts, smaller steps, longer models, another camera",
            seed_base=UNSEEN_SEED_BASE,
            manual_config=UNSEEN_CONFIG,
            datasets=False,
            noise=UNSEEN_NOISE,
        ),
        Track(
            "style",
            "the eca manuals drawn in the instruction-booklet style the corrector's renderer "
            "does not have",
            style="booklet",
        ),
    )
}


def track_of(config: dict) -> Track:
    """The track of a results.json ``config`` (a run from before tracks was on ``eca``)."""
    return get_track(str(config.get("track", DEFAULT_TRACK)))


def get_track(name: str) -> Track:
    """The track called ``name``; a one-line BenchError naming the known tracks otherwise."""
    try:
        return TRACKS[name]
    except KeyError:
        raise BenchError(
            f"unknown track {name!r}; known tracks: {', '.join(sorted(TRACKS))}"
        ) from None

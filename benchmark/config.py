"""The options of one benchmark run, checked when it is made."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from benchmark.errors import BenchError
from legoeca.noise import NoiseConfig

CORRECTOR_VIEWS = ("clean", "noisy")
#: The default noise of the `eca` and `style` tracks, calibrated so that the assembler-alone
#: row lands on the paper's MEPNet row (docs/reference/protocol.md, "Calibration";
#: `perf/calibrate_noise.py`); each track declares its own (`benchmark.tracks.Track.noise`).
#: It is lower than the dataset's default on purpose: the two answer different questions.
DEFAULT_NOISE = "gaussian:sigma=0/250,per=manual"
#: The `unseen` track's noise, calibrated with its generator configuration on the paper's
#: Synthetic-LEGO row (docs/reference/tracks.md, "unseen").
UNSEEN_NOISE = "gaussian:sigma=45"
DEFAULT_TRACK = "eca"  # the test setting of a run (benchmark.tracks)
ISOLATIONS = ("sandbox", "in-process")
#: The sealed corrector's limits (docs/reference/seal.md, "Limits"): its data memory (heap and
#: private writable mappings, RLIMIT_DATA; CUDA's address-space reservations do not count, so a GPU
#: works), and the CPU seconds of one correct() call or of its start (RLIMIT_CPU, reset per
#: call; all its threads count). `legoeca-bench run --memory-limit / --cpu-limit` raise them.
DEFAULT_MEMORY_GIB = 8.0
DEFAULT_CPU_S = 1200.0


@dataclass(frozen=True)
class BenchConfig:
    """One benchmark run: which corrector and assembler, the noise, the view, the track, the
    sizes, the seed, the worker count and where the corrector runs (neither of the last two
    changes a result; ``in-process`` is for tests and debugging, it does not seal the
    corrector)."""

    corrector: str
    assembler: str = "default"
    #: the assembler's noise (``--noise``); None: the track's calibrated default
    noise: str | None = None
    corrector_view: str = "clean"
    #: the test setting (:mod:`benchmark.tracks`): which manuals and how they are drawn
    track: str = DEFAULT_TRACK
    image_size: int = 512
    points_per_part: int = 10_000
    seed: int = 0
    workers: int = 1
    isolation: str = "sandbox"
    memory_limit_gib: float = DEFAULT_MEMORY_GIB  # the sealed corrector's limits
    cpu_limit_s: float = DEFAULT_CPU_S
    #: plug-in options the corrector is built with (``PluginEnv.options``), e.g. ``checkpoint``
    corrector_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.corrector_view not in CORRECTOR_VIEWS:
            raise BenchError(
                f"corrector view {self.corrector_view!r} is not one of {', '.join(CORRECTOR_VIEWS)}"
            )
        if self.image_size < 16:
            raise BenchError(f"image size {self.image_size} is too small (at least 16)")
        if self.points_per_part < 1:
            raise BenchError(f"points per part must be at least 1, got {self.points_per_part}")
        if self.isolation not in ISOLATIONS:
            raise BenchError(f"isolation {self.isolation!r} is not one of {', '.join(ISOLATIONS)}")
        if self.workers < 1:
            raise BenchError(f"workers must be at least 1, got {self.workers}")
        from benchmark.tracks import get_track

        track = get_track(self.track)  # a one-line error naming the known tracks
        if self.noise is None:
            object.__setattr__(self, "noise", track.noise)
        NoiseConfig.parse(self.noise)  # fail early, in the main process, on a bad --noise

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def manual_noises(noise: str, run_seed: int, manual_seeds: Sequence[int]) -> list[NoiseConfig]:
    """The noise of each of a run's manuals, in the order given (docs/reference/protocol.md, "One
    sigma per manual").

    Sigma drawn per step: ``noise`` itself for every manual. ``per=manual``: one sigma per
    manual, *stratified* over the run: each manual draws two uniforms from
    :func:`legoeca.seeds.bench_sigma_rng`; the first ranks the manuals, and rank r of n takes
    the quantile (r + second) / n of the sigma distribution. So every level (or every n-th of
    the range) gets its share of the manuals to within one, not a binomial share, and the
    draw depends on the set of manuals and the run seed, not on their order.
    """
    from legoeca.seeds import bench_sigma_rng

    config = NoiseConfig.parse(noise)
    if config.per == "step":
        return [config] * len(manual_seeds)
    draws = {s: bench_sigma_rng(run_seed, s).random(2) for s in manual_seeds}
    ranked = sorted(set(manual_seeds), key=lambda s: (draws[s][0], s))
    n = len(ranked)
    fixed = {s: config.at_quantile((r + draws[s][1]) / n) for r, s in enumerate(ranked)}
    return [fixed[s] for s in manual_seeds]

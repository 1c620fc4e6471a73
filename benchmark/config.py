"""The options of one benchmark run, checked when it is made."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from benchmark.errors import BenchError
from benchmark.tracks import DEFAULT_TRACK, get_track
from legoeca.noise import NoiseConfig

CORRECTOR_VIEWS = ("clean", "noisy")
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
        track = get_track(self.track)  # a one-line error naming the known tracks
        if self.noise is None:
            object.__setattr__(self, "noise", track.noise)
        NoiseConfig.parse(self.noise)  # fail early, in the main process, on a bad --noise

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

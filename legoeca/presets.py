"""Named dataset presets (docs/guide/generate.md, "Presets"): `legoeca generate --preset paper`
makes LEGO-ECA at the paper's scale in one command, and says what that will cost before it starts.

A preset fixes what decides the dataset's size: the manual count and the noise, whose noisy
copies per step are chosen so that the examples left after de-duplication come to the paper's
count. The projection uses rates measured on the reference machine (2 cores, docs/RESULTS.md,
"Dataset"); the progress bar's ETA takes over once shards finish.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import UserError


@dataclass(frozen=True)
class Preset:
    """A dataset preset: manuals, noise, and what it aims at and costs per manual."""

    name: str
    manuals: int
    noise: str  # a --noise text (legoeca.noise.NoiseConfig.parse)
    target_examples: int  # the paper's count this preset aims at
    examples_per_manual: float  # measured (docs/RESULTS.md, "Dataset")
    cpu_seconds_per_manual: float  # measured: one worker's time per manual
    bytes_per_example: float  # measured: shard bytes per example

    def projection(self, manuals: int, workers: int, shards: int | None = None) -> str:
        """One line: the examples, wall time and disk that `manuals` manuals of this preset
        take on `workers` workers (never more busy than there are `shards`, default one per
        manual), at the reference machine's rates; readable at every size (a 1-manual run is
        not rounded to zero)."""
        examples = manuals * self.examples_per_manual
        busy = max(1, min(workers, shards or manuals))
        seconds = manuals * self.cpu_seconds_per_manual / busy
        size = examples * self.bytes_per_example
        plural = "" if manuals == 1 else "s"
        return (
            f"preset {self.name}: {manuals:,} manual{plural}, about {_count(examples)} examples; "
            f"projected {_duration(seconds)} with {workers} workers and {_size(size)} on disk "
            "(rates of the reference 2-core machine, docs/RESULTS.md)"
        )


def _digits(x: float) -> str:
    """`x` (>= 0) to three significant digits, at least (2.46, 41.3, 120, 1,234)."""
    if x >= 100:
        return f"{x:,.0f}"
    return f"{x:.1f}" if x >= 10 else f"{x:.2f}"


def _count(n: float) -> str:
    """A projected count: whole below a thousand, else to three significant digits."""
    if n < 1000:
        return f"{n:.0f}"
    scale = 10 ** (len(str(int(n))) - 3)
    return f"{round(n / scale) * scale:,}"


def _duration(seconds: float) -> str:
    """Seconds, minutes or hours: the largest unit that leaves at least one whole unit."""
    if seconds < 60:
        return f"{_digits(seconds)} s"
    if seconds < 3600:
        return f"{_digits(seconds / 60)} min"
    return f"{_digits(seconds / 3600)} h"


def _size(nbytes: float) -> str:
    """Bytes in KiB, MiB or GiB: the largest unit that leaves at least one whole unit."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20)):
        if nbytes >= scale:
            return f"{_digits(nbytes / scale)} {unit}"
    return f"{_digits(nbytes / 2**10)} KiB"


# rates from `perf/perf_generate.py --manuals 16 --workers 2` (preset paper) on the reference
# machine (docs/notes/2026-12-render-floor.md, "The draw pass": CPU seconds per manual of the new
# code with the renderer's own draw pass and the assembler's fourth round; bytes with schema-2
# crops)
PRESETS = {
    "paper": Preset(
        name="paper",
        manuals=1429,
        noise="gaussian:sigma=100-180,copies=9",
        target_examples=120_000,
        examples_per_manual=84.3,
        cpu_seconds_per_manual=12.4,
        bytes_per_example=26_500.0,
    ),
}


def get_preset(name: str) -> Preset:
    """The preset called `name`; a UserError naming the known ones otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise UserError(f"--preset {name!r}: use one of {', '.join(PRESETS)}") from None

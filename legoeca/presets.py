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

    def projection(self, manuals: int, workers: int) -> str:
        """One line: the examples, wall time and disk that `manuals` manuals of this preset
        take on `workers` workers, at the reference machine's rates."""
        examples = manuals * self.examples_per_manual
        hours = manuals * self.cpu_seconds_per_manual / max(workers, 1) / 3600
        gib = examples * self.bytes_per_example / 2**30
        return (
            f"preset {self.name}: {manuals} manuals, about {examples / 1000:.0f}k examples; "
            f"projected {hours:.1f} h with {workers} workers and {gib:.1f} GiB on disk "
            "(rates of the reference 2-core machine, docs/RESULTS.md)"
        )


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

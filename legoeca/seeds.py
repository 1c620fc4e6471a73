"""Every seed of legoeca and legoeca-bench, and the split rule, in one place
(docs/reference/seeds.md).

Each random stream is a ``numpy.random.SeedSequence`` of a few integers and a *purpose*: a
named constant saying what the stream is for, so two streams never share entropy by accident.
The values below are the ones the first datasets were generated with; changing any of them
changes every shard and every benchmark result, so they are pinned by tests.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

SPLITS = ("train", "val", "test")
DEFAULT_SPLITS: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train / val / test, by manual

#: Benchmark manuals generated from run seed ``S`` are drawn, in order, from the seeds
#: ``BENCH_SEED_BASE + S * MAX_BENCH_SEEDS + i`` whose split under the default fractions is
#: ``test``. A dataset generated with the default fractions puts every such seed in its test
#: split whatever its master seed, so no benchmark manual can be a training manual (with other
#: fractions, the 63-bit seeds of ``legoeca generate`` make a collision with this range
#: astronomically unlikely, not impossible).
BENCH_SEED_BASE = 2**40
#: The benchmark's ``unseen`` track draws its manuals by the same rule from this base instead
#: (its own range for run seeds below 2**16, and test manuals of any default-fraction dataset).
UNSEEN_SEED_BASE = 2**41
MAX_BENCH_SEEDS = 2**24
MAX_BENCH_MANUALS = MAX_BENCH_SEEDS // 20


class Purpose(IntEnum):
    """What a stream derived from a manual seed is for (the last SeedSequence entry)."""

    MANUAL_LAYOUT = 0x1E60  # the manual generator's draws: parts, colours, placements
    SPLIT = 0x5B17  # the manual's train/val/test split
    NOISE = 0x9015E  # one noisy copy of a step image (generation)
    COPIES = 0xC0B1E5  # how many noisy copies a step gets (generation)
    SIGMA = 0x516A  # the one noise sigma of a whole manual, under ``per=manual`` (generation)
    REMAKE = 0x4E3A4E  # the layout seed of a manual made again after stalling below min_steps


class BenchPurpose(IntEnum):
    """What a benchmark stream of (run seed, manual seed, step) is for."""

    NOISE = 1  # the assembler's noisy copy of the step image (both chains see it)
    CORRECTOR = 2  # the seed a corrector is given for the step (``StepView.seed``)
    SIGMA = 3  # the one noise sigma of a manual under ``per=manual`` (no step: [S, seed, 3])
    PICTURE = 4  # whether the report samples the step's pictures (harness only, after the run)


def manual_seed(master_seed: int, index: int) -> int:
    """The seed of manual ``index`` of a dataset: SeedSequence(master, index), a 63-bit int."""
    hi, lo = np.random.SeedSequence([master_seed, index]).generate_state(2, np.uint32)
    return int((int(hi) << 32 | int(lo)) >> 1)


def split_of(seed: int, fractions: tuple[float, float, float] = DEFAULT_SPLITS) -> str:
    """A manual's split: a deterministic function of its seed (splits are by manual)."""
    u = int(np.random.SeedSequence([seed, int(Purpose.SPLIT)]).generate_state(1)[0]) / 2.0**32
    edges = np.cumsum(fractions)
    return SPLITS[min(int(np.searchsorted(edges, u, side="right")), len(SPLITS) - 1)]


def manual_layout_rng(seed: int) -> np.random.Generator:
    """The generator the manual generator draws a manual's content from."""
    return np.random.default_rng(np.random.SeedSequence([seed, int(Purpose.MANUAL_LAYOUT)]))


def remake_seed(seed: int, attempt: int) -> int:
    """The layout seed of remake ``attempt`` (1, 2, ...) of the manual with seed ``seed``, made
    again because its layout stalled below ``min_steps``: SeedSequence(seed, attempt, REMAKE),
    a 63-bit int; the manual keeps ``seed`` as its seed (its noise and split streams)."""
    if attempt < 1:
        raise ValueError(f"a remake's attempt counts from 1, got {attempt}")
    seq = np.random.SeedSequence([seed, attempt, int(Purpose.REMAKE)])
    hi, lo = seq.generate_state(2, np.uint32)
    return int((int(hi) << 32 | int(lo)) >> 1)


def noise_rng(seed: int, step: int, copy: int) -> np.random.Generator:
    """The generator of one noisy copy: ``apply_noise(image, noise_rng(...), noise)`` redraws
    it."""
    return np.random.default_rng(np.random.SeedSequence([seed, step, copy, int(Purpose.NOISE)]))


def copies_rng(seed: int, step: int) -> np.random.Generator:
    """The generator that draws how many noisy copies step ``step`` of a manual gets."""
    return np.random.default_rng(np.random.SeedSequence([seed, step, int(Purpose.COPIES)]))


def manual_sigma_rng(seed: int) -> np.random.Generator:
    """The generator of a manual's one noise sigma when the noise is drawn ``per=manual``."""
    return np.random.default_rng(np.random.SeedSequence([seed, int(Purpose.SIGMA)]))


def bench_manual_seeds(n: int, run_seed: int, base: int = BENCH_SEED_BASE) -> list[int]:
    """The seeds of the ``n`` on-the-fly test manuals of a benchmark run: from
    ``base + run_seed * MAX_BENCH_SEEDS`` on, those whose split is ``test`` (BENCH_SEED_BASE;
    the ``unseen`` track passes UNSEEN_SEED_BASE).

    Raises ValueError with a one-line reason when ``n`` or ``run_seed`` is out of range."""
    if not 1 <= n <= MAX_BENCH_MANUALS:
        raise ValueError(f"--manuals must be between 1 and {MAX_BENCH_MANUALS}, got {n}")
    if run_seed < 0:
        raise ValueError(f"--seed must be non-negative, got {run_seed}")
    first = base + run_seed * MAX_BENCH_SEEDS
    out = []
    for candidate in range(first, first + MAX_BENCH_SEEDS):
        if split_of(candidate) == "test":
            out.append(candidate)
            if len(out) == n:
                return out
    raise ValueError(f"--manuals {n}: not enough test seeds for run seed {run_seed}")


def bench_step_seed(
    run_seed: int, manual_seed: int, step: int, purpose: BenchPurpose
) -> np.random.SeedSequence:
    """The SeedSequence of one benchmark step's stream for ``purpose``."""
    return np.random.SeedSequence([run_seed, manual_seed, step, int(purpose)])


def bench_noise_rng(run_seed: int, manual_seed: int, step: int) -> np.random.Generator:
    """The generator of the assembler's noisy copy of a benchmark step image."""
    return np.random.default_rng(bench_step_seed(run_seed, manual_seed, step, BenchPurpose.NOISE))


def bench_sigma_rng(run_seed: int, manual_seed: int) -> np.random.Generator:
    """The generator of a benchmark manual's one noise sigma under ``per=manual``."""
    seq = np.random.SeedSequence([run_seed, manual_seed, int(BenchPurpose.SIGMA)])
    return np.random.default_rng(seq)


def corrector_seed(run_seed: int, manual_seed: int, step: int) -> int:
    """``StepView.seed``: a 32-bit seed for a corrector's own draws; recovering the manual seed
    from it needs the run seed."""
    seq = bench_step_seed(run_seed, manual_seed, step, BenchPurpose.CORRECTOR)
    return int(seq.generate_state(1)[0])


def picture_sampled(run_seed: int, manual_seed: int, step: int, one_in: int) -> bool:
    """Whether the report's step pictures sample step ``step`` of a manual: 1 in ``one_in``
    steps, by the first uint32 of [S, seed, k, PICTURE] modulo ``one_in``; nothing of the run
    draws from this stream (docs/guide/benchmark.md, "Report")."""
    seq = bench_step_seed(run_seed, manual_seed, step, BenchPurpose.PICTURE)
    return int(seq.generate_state(1)[0]) % one_in == 0


def cd_sampling_seed(run_seed: int) -> int:
    """The seed of the Chamfer surface samples (part i of the true model uses this + i)."""
    return run_seed

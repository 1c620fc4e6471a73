"""Where the benchmark's manuals come from: generated on the fly (test seeds only) or read from
a dataset's split; and the id a manual has in the output tables."""

from __future__ import annotations

import dataclasses

from benchmark.errors import BenchError
from legoeca.manual import Manual, ManualConfig, generate_manual
from legoeca.seeds import BENCH_SEED_BASE, bench_manual_seeds


def generated_manuals(
    n: int,
    seed: int,
    config: ManualConfig | None = None,
    base: int = BENCH_SEED_BASE,
    workers: int = 1,
) -> list[Manual]:
    """``n`` procedural test manuals of run seed ``seed``, disjoint from any training manual
    (:func:`legoeca.seeds.bench_manual_seeds` from ``base``; pure in the seed), made on
    ``workers`` local processes when there are enough of them to pay for the start."""
    try:
        seeds = bench_manual_seeds(n, seed, base)
    except ValueError as exc:
        raise BenchError(str(exc)) from None
    if workers <= 1 or n < PARALLEL_FROM * workers:
        return [generate_manual(s, config) for s in seeds]
    from legoeca.executors import ExecutorConfig, LocalExecutor

    size = -(-n // (4 * workers))
    chunks = [seeds[i : i + size] for i in range(0, n, size)]
    done = dict(
        LocalExecutor(ExecutorConfig(workers=workers)).map_unordered(
            _generate_chunk,
            [(c, config) for c in chunks],
            [f"manuals of seeds {c[0]}..{c[-1]}" for c in chunks],
        )
    )
    return [m for i in range(len(chunks)) for m in done[i]]


#: Manuals per worker below which generating them here is quicker than starting processes.
PARALLEL_FROM = 8


def _generate_chunk(seeds: list[int], config: ManualConfig | None) -> list[Manual]:
    return [generate_manual(s, config) for s in seeds]


def dataset_manuals(folder: str, split: str = "test", limit: int | None = None) -> list[Manual]:
    """The manuals of one split of a generated dataset (``legoeca generate``)."""
    from legoeca.errors import UserError
    from legoeca.shards import open_dataset

    try:
        reader = open_dataset(folder)
        out = []
        for manual in reader.manuals(split):
            out.append(manual)
            if limit is not None and len(out) >= limit:
                break
    except (UserError, FileNotFoundError, OSError, ValueError) as exc:
        raise BenchError(f"--data {folder}: {exc}") from exc
    if not out:
        raise BenchError(f"--data {folder}: no manuals in split {split!r}")
    return out


def with_image_size(manual: Manual, size: int) -> Manual:
    """The same manual drawn at ``size`` x ``size`` pixels (same framing, same model)."""
    cam = dataclasses.replace(manual.camera, width=size, height=size)
    return dataclasses.replace(manual, camera=cam)


def manual_id(manual: Manual) -> str:
    """The ``manual`` column of the output tables: the manual's seed (outputs only; a
    corrector sees an opaque id instead, see :mod:`benchmark.views`)."""
    return str(manual.seed)

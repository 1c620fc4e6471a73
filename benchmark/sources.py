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
    ``workers`` local processes (each manual is a pure function of its seed, so the same)."""
    try:
        seeds = bench_manual_seeds(n, seed, base)
    except ValueError as exc:
        raise BenchError(str(exc)) from None
    if workers <= 1 or len(seeds) <= 1:
        return _make_manuals(seeds, config)
    from legoeca.executors import ExecutorConfig, open_executor

    size = -(-len(seeds) // (4 * workers))
    chunks = [seeds[i : i + size] for i in range(0, len(seeds), size)]
    made: dict[int, list[Manual]] = {}
    with open_executor(ExecutorConfig(workers=workers)) as pool:
        names = [f"manuals {c[0]}..{c[-1]}" for c in chunks]
        for i, part in pool.map_unordered(_make_manuals, [(c, config) for c in chunks], names):
            made[i] = part
    return [m for i in range(len(chunks)) for m in made[i]]


def _make_manuals(seeds: list[int], config: ManualConfig | None) -> list[Manual]:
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

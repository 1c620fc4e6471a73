"""Many manuals: build each process's tools and corrector, run the manuals (in parallel over
``config.workers`` processes), and gather the per-part table and Table 1 metrics."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.config import BenchConfig
from benchmark.correctors.base import Corrector
from benchmark.errors import BenchError
from benchmark.metrics import PER_PART_COLUMNS, score_setwise
from benchmark.registry import open_built_corrector
from benchmark.setwise import ManualResult, manual_noises, run_manual
from benchmark.sources import manual_id
from legoeca.manual import Manual
from legoeca.noise import NoiseConfig
from legoeca.tools import open_tools

RendererFactory = Callable[[int], Any]


@contextlib.contextmanager
def open_corrector(
    config: BenchConfig,
    hidden_paths: Sequence[Path | str] = (),
    renderer_factory: RendererFactory | None = None,
) -> Iterator[Corrector]:
    """The ONE place a run's corrector is made, on one straight path each way. By default it
    runs in a sealed process of its own (:class:`benchmark.sandbox.SandboxedCorrector`,
    ``hidden_paths`` covered), whose child (:mod:`benchmark.sandbox_child`) builds it with
    :func:`benchmark.registry.open_built_corrector`: it never holds the ground truth the
    harness keeps, and gets the oracle's truth only through ``correct_with_truth``.
    ``isolation="in-process"`` (tests, debugging) builds it here the same way, with a
    renderer of its own that never drew the ground truth."""
    if config.isolation == "sandbox":
        from benchmark.sandbox import SandboxedCorrector

        with SandboxedCorrector(
            config.corrector,
            config.image_size,
            hidden_paths=hidden_paths,
            options=config.corrector_options,
            memory_gib=config.memory_limit_gib,
            cpu_s=config.cpu_limit_s,
        ) as corrector:
            yield corrector
        return
    with open_built_corrector(
        config.corrector,
        config.image_size,
        config.corrector_options,
        renderer_factory=renderer_factory,
    ) as (corrector, _):
        yield corrector


@contextlib.contextmanager
def _process(
    config: BenchConfig,
    assembler: Any,
    renderer_factory: RendererFactory | None,
    hidden_paths: Sequence[Path | str],
) -> Iterator[Callable[[Manual, NoiseConfig], ManualResult]]:
    """One process's tools and corrector, as a function that runs one manual at its noise."""
    spec = config.assembler if assembler is None else assembler
    with (
        open_tools(config.image_size, spec, renderer_factory=renderer_factory) as tools,
        open_corrector(config, hidden_paths, renderer_factory) as corrector,
    ):
        yield lambda manual, noise: run_manual(manual, config, tools, corrector, noise)


def _run_chunk(
    manuals: list[tuple[Manual, NoiseConfig]],
    config: BenchConfig,
    assembler: Any = None,
    renderer_factory: RendererFactory | None = None,
    hidden_paths: Sequence[Path | str] = (),
) -> list[ManualResult]:
    """Run (manual, noise) pairs in one process with one set of tools (a joblib task)."""
    with _process(config, assembler, renderer_factory, hidden_paths) as run:
        return [run(m, noise) for m, noise in manuals]


def _chunks(items: list, n_chunks: int) -> list[list]:
    """Split a list into at most n_chunks contiguous, nearly equal runs."""
    n_chunks = max(1, min(n_chunks, len(items)))
    size = math.ceil(len(items) / n_chunks)
    return [items[i : i + size] for i in range(0, len(items), size)]


def run_benchmark(
    manuals: Iterable[Manual],
    config: BenchConfig,
    *,
    progress: bool = True,
    assembler: Any = None,
    renderer_factory: RendererFactory | None = None,
    hidden_paths: Sequence[Path | str] = (),
    executor: Any = None,
) -> list[ManualResult]:
    """Run every manual (in parallel over ``config.workers`` processes, or on the executor
    ``executor``, a :class:`legoeca.executors.ExecutorConfig`) and return the results in the
    order of ``manuals``; the output depends on neither the worker count nor the executor.

    ``assembler`` (a factory called with the env, or an instance; default: the spec in
    ``config.assembler``) and ``renderer_factory`` (image size -> renderer) are hooks for
    tests and programs; the CLI uses the names in ``config``. ``hidden_paths`` (the dataset
    and output folders) are covered in the corrector's sandbox.
    """
    from tqdm import tqdm

    manuals = list(manuals)
    if not manuals:
        raise BenchError("no manuals to run")
    noises = manual_noises(config.noise, config.seed, [m.seed for m in manuals])
    work = list(zip(manuals, noises, strict=True))
    if renderer_factory is None:
        from legoeca.render.backend import select_backend

        select_backend()  # probe once here; workers inherit the choice through the environment
    bar = tqdm(
        total=len(manuals),
        unit="manual",
        desc=f"bench {config.corrector}",
        disable=not progress,
        dynamic_ncols=True,
    )
    results: list[ManualResult] = []
    try:
        if config.workers == 1 and (executor is None or executor.kind == "local"):
            with _process(config, assembler, renderer_factory, hidden_paths) as run:
                for m, noise in work:
                    results.append(run(m, noise))
                    bar.update(1)
        else:  # chunks of manuals on local processes or a Dask cluster, joined in order
            from legoeca.errors import UserError
            from legoeca.executors import ExecutorConfig, open_executor

            with open_executor(executor or ExecutorConfig(workers=config.workers)) as pool:
                chunks = _chunks(work, 4 * pool.workers)
                tasks = [(c, config, assembler, renderer_factory, hidden_paths) for c in chunks]
                names = [f"manuals {manual_id(c[0][0])}..{manual_id(c[-1][0])}" for c in chunks]
                done: dict[int, list[ManualResult]] = {}
                for i, chunk_result in pool.map_unordered(
                    _run_chunk, tasks, names, (BenchError, UserError)
                ):
                    done[i] = chunk_result
                    bar.update(len(chunk_result))
            results = [r for i in range(len(chunks)) for r in done[i]]
    finally:
        bar.close()
    return results


def iter_rows(results: Iterable[ManualResult]) -> Iterator[dict]:
    """Every part row of every manual, in run order."""
    for r in results:
        yield from r.rows


def results_table(results: Iterable[ManualResult]) -> pd.DataFrame:
    """The per-part table of a run: metrics.PER_PART_COLUMNS first, then the extra columns."""
    df = pd.DataFrame(list(iter_rows(results)))
    extra = [c for c in df.columns if c not in PER_PART_COLUMNS]
    return df[PER_PART_COLUMNS + extra]


def mean_cd(results: Iterable[ManualResult]) -> dict[str, float | None]:
    """Chamfer distance of each row: the mean over manuals (NaN ones, empty shapes, left out)."""
    results = list(results)
    out: dict[str, float | None] = {}
    for key in ("assembler", "corrected"):
        vals = [r.cd[key] for r in results if math.isfinite(r.cd[key])]
        out[key] = float(np.mean(vals)) if vals else None
    return out


def run_metrics(results: list[ManualResult]) -> tuple[pd.DataFrame, dict]:
    """The per-part table and the Table 1 metrics of a run (assembler row: the alone chain)."""
    df = results_table(results)
    return df, score_setwise(df, mean_cd(results))

"""render-rank's training tables (docs/models/render-rank.md, "Training data"): every part of
every replayed step (:mod:`benchmark.replay`, true and wrong history) as one group of
candidate rows with their features and labels.

A candidate is positive when it is a true pose of that part type in the step (the labeller's
rule: lattice position and symmetry-equivalent yaw; twins interchangeable), unless another
part of the same type already sits there at its current pose (moving onto a place a twin
holds is no fix). Features come from the corrector's own code path, in its first pass (the
other parts at the assembler's poses), so training and inference see the same numbers.
Each manual is one task of the trainer's executor (local processes, Dask, SLURM); a table
depends on the manuals and seeds only, never on the executor or the worker count.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.replay import ReplayStep, chain_noises, true_history, wrong_history
from legoeca import atomic
from legoeca.assembly import same_pose
from legoeca.executors import ExecutorConfig, open_executor

HISTORIES = ("true", "wrong")


@dataclass(frozen=True)
class Table:
    """Candidate rows of many groups (one group = one part of one step): features ``x``,
    labels ``y``, group sizes, and per group (manual seed, step, part, history index)."""

    x: np.ndarray
    y: np.ndarray
    sizes: np.ndarray
    groups: np.ndarray  # (G, 4) int64

    @staticmethod
    def join(tables: Sequence[Table]) -> Table:
        if not tables:
            return Table(np.zeros((0, 0), np.float32), np.zeros(0, np.int8), *_empty())
        return Table(
            np.concatenate([t.x for t in tables]),
            np.concatenate([t.y for t in tables]),
            np.concatenate([t.sizes for t in tables]),
            np.concatenate([t.groups for t in tables]),
        )

    def starts(self) -> np.ndarray:
        """Index of each group's first row (its current pose)."""
        return np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.int64)


def _empty() -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(0, np.int64), np.zeros((0, 4), np.int64)


def labels(step: ReplayStep, i: int, poses, catalog) -> np.ndarray:
    """1 where a candidate is a true pose of part i's type that no twin holds already."""
    part_id = step.view.parts[i].part_id
    part = catalog[part_id]
    twins = [p.pose for j, p in enumerate(step.view.parts) if j != i and p.part_id == part_id]
    free = [
        t.pose
        for t in step.truth
        if t.part_id == part_id and not any(same_pose(part, t.pose, q) for q in twins)
    ]
    return np.array([any(same_pose(part, p, t) for t in free) for p in poses], np.int8)


def collect(steps: Iterable[ReplayStep], env) -> Table:
    """The table of some replayed steps, built with the corrector's own feature code."""
    from .corrector import RenderRankCorrector

    rows: list[tuple[ReplayStep, int, object, np.ndarray]] = []
    current: list[ReplayStep] = []

    def record(view, i, cands, x) -> None:
        rows.append((current[0], i, cands, x))

    corrector = RenderRankCorrector(env, recorder=record)
    for step in steps:
        current[:] = [step]
        corrector.correct(step.view)
    if not rows:
        return Table.join([])
    xs, ys, sizes, groups = [], [], [], []
    for step, i, cands, x in rows:
        xs.append(x)
        ys.append(labels(step, i, cands.poses, env.catalog))
        sizes.append(len(x))
        groups.append((step.manual_seed, step.step, i, HISTORIES.index(step.history)))
    return Table(
        np.concatenate(xs),
        np.concatenate(ys),
        np.array(sizes, np.int64),
        np.array(groups, np.int64),
    )


def collect_chunk(
    data: str, split: str, seeds: list[int], noises: list, run_seed: int, image_size: int | None
) -> Table:
    """One worker's share: the true and the wrong history of the manuals ``seeds`` (at
    ``image_size``, default the dataset's own)."""
    from legoeca.plugins import PluginEnv
    from legoeca.shards import open_dataset
    from legoeca.tools import open_tools

    reader = open_dataset(data)
    manuals = {e.seed: e.manual for e in reader.manual_entries(split)}
    if image_size is None:
        image_size = next(iter(manuals.values())).camera.width
    with open_tools(image_size) as tools:
        env = PluginEnv(tools.renderer, tools.catalog, image_size, {})
        tables = []
        for seed, noise in zip(seeds, noises, strict=True):
            tables.append(collect(true_history(reader, split, image_size, seeds={seed}), env))
            wrong = wrong_history(manuals[seed], tools, noise, run_seed, image_size)
            tables.append(collect(wrong, env))
    return Table.join(tables)


def collect_split(
    data: Path,
    split: str,
    run_seed: int,
    executor: ExecutorConfig | None = None,
    image_size: int | None = None,
    noise: str | None = None,
    limit: int | None = None,
    cache: Path | None = None,
) -> Table:
    """The table of a dataset split (at most ``limit`` manuals), in stored manual order; the
    wrong histories use the benchmark's noise stream of ``run_seed`` (``noise`` default: the
    `eca` track's). Manuals run as tasks of ``executor`` (default: here, one process). With
    ``cache``, each manual's table is kept there as it is done and reused by a later call (a
    resumed run)."""
    from legoeca.shards import open_dataset

    seeds = [e.seed for e in open_dataset(data).manual_entries(split)][:limit]
    noises = chain_noises(seeds, run_seed, noise)
    done: dict[int, Table] = {}
    tasks, numbers = [], []
    for i, (seed, n) in enumerate(zip(seeds, noises, strict=True)):
        path = None if cache is None else cache / f"{split}-{run_seed}-{seed}.npz"
        if path is not None and path.is_file():
            done[i] = load_table(path)
            continue
        tasks.append((str(data), split, [seed], [n], run_seed, image_size))
        numbers.append((i, path))
    config = executor or ExecutorConfig()
    with contextlib.ExitStack() as stack:
        if config.kind == "local" and config.workers == 1:
            results = enumerate(collect_chunk(*t) for t in tasks)
        else:
            pool = stack.enter_context(open_executor(config))
            names = [f"manual {t[2][0]}" for t in tasks]
            results = pool.map_unordered(collect_chunk, tasks, names)
        for k, table in results:
            i, path = numbers[k]
            done[i] = table
            if path is not None:
                save_table(table, path)
    return Table.join([done[i] for i in range(len(seeds))])


def save_table(table: Table, path: Path) -> None:
    """Write a table as one .npz (written whole, then renamed into place)."""
    with atomic.writing(path, mkdir=True) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, x=table.x, y=table.y, sizes=table.sizes, groups=table.groups)


def load_table(path: Path) -> Table:
    z = np.load(path)
    return Table(z["x"], z["y"], z["sizes"], z["groups"])

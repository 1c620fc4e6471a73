"""The setwise sequential protocol of legoeca-bench (FACTS §8), one manual at a time.

For each test manual, two chains start from an empty shape and walk its steps in order:

- the *corrected* chain: the step's noisy manual image and the predicted shape so far go to
  the assembler; its poses, the clean (or noisy) manual image and the same predicted shape go
  to the corrector; the corrected poses are added to the shape the next step starts from;
- the *assembler-alone* chain (the paper's "MEPNet" row): the same, with nobody correcting.

The manual image of step k is the clean render of the ground-truth model after step k (that
is the manual); the noisy copy is drawn once per (run seed, manual, step), so both chains see
the same noisy image. Renders given to the corrector show the predicted history only.

Choices (documented in docs/BENCHMARK.md):

- Poses go into the shape as they are, unchecked (``Assembly.add(check=False)``): what the
  assembler or corrector says is what the shape becomes, so scores and history agree. Whether a
  corrected pose was a valid placement on the predicted shape is recorded (``cor_valid``).
- While both chains hold the same shape, the assembler is called once for both (it is a pure
  function of its input); they split at the first step where the corrector changes a pose.
- Each step's poses are matched to the ground truth per part type with
  :func:`legoeca.labels.match_and_label`, separately for the assembler's poses, the corrected
  poses and the alone chain's poses.
- Chamfer distance per manual compares the final predicted shape with the ground-truth model
  (``points_per_part`` seeded points per part); the reported CD is the mean over manuals.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from benchmark.correctors.base import (
    Corrector,
    CorrectorEnv,
    StepTruth,
    StepView,
    ViewPart,
    uses_ground_truth,
)
from benchmark.errors import BenchError
from benchmark.metrics import (
    PER_PART_COLUMNS,
    STATUSES,
    chamfer_distance_twins,
    score_setwise,
)
from legoeca.assemblers.base import StepInput, StepPart
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.labels import match_and_label
from legoeca.manual import Manual, ManualConfig, generate_manual
from legoeca.noise import NoiseConfig, apply_noise
from legoeca.parts import Catalog, default_catalog

#: Benchmark manuals generated from ``--seed S`` are drawn, in order, from the seeds
#: ``BENCH_SEED_BASE + S * MAX_BENCH_SEEDS + i`` whose split under ``legoeca generate``'s
#: default fractions (:func:`legoeca.generate.split_of`) is ``test``. A dataset generated with
#: the default fractions puts every such seed in its test split whatever its master seed, so no
#: benchmark manual can be a training manual (with other fractions the 63-bit seeds of
#: ``legoeca generate`` make a collision with this range astronomically unlikely, not
#: impossible).
BENCH_SEED_BASE = 2**40
MAX_BENCH_SEEDS = 2**24

CORRECTOR_VIEWS = ("clean", "noisy")


@dataclass(frozen=True)
class BenchConfig:
    """One benchmark run: which corrector and assembler, the noise, the view, the sizes, the
    seed and the worker count (the worker count never changes a result)."""

    corrector: str
    assembler: str = "default"
    noise: str = "gaussian"
    corrector_view: str = "clean"
    image_size: int = 512
    points_per_part: int = 10_000
    seed: int = 0
    workers: int = 1

    def __post_init__(self) -> None:
        if self.corrector_view not in CORRECTOR_VIEWS:
            raise BenchError(
                f"corrector view {self.corrector_view!r} is not one of {', '.join(CORRECTOR_VIEWS)}"
            )
        if self.image_size < 16:
            raise BenchError(f"image size {self.image_size} is too small (at least 16)")
        if self.points_per_part < 1:
            raise BenchError(f"points per part must be at least 1, got {self.points_per_part}")
        if self.workers < 1:
            raise BenchError(f"workers must be at least 1, got {self.workers}")
        NoiseConfig.parse(self.noise)  # fail early, in the main process, on a bad --noise

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class ManualResult:
    """What one manual produced: one row per part per step, the Chamfer distances, timing."""

    manual: str
    rows: list[dict]
    cd: dict[str, float]
    seconds: float
    cpu_seconds: float
    ground_truth_used: bool


@dataclass
class Tools:
    """The per-process objects of a run: renderer, assembler, corrector, catalog."""

    renderer: Any
    assembler: Any
    corrector: Corrector
    catalog: Catalog
    owned: list = field(default_factory=list)

    def close(self) -> None:
        for obj in reversed(self.owned):
            close = getattr(obj, "close", None)
            if close is not None:
                close()


# ------------------------------------------------------------------------- manual sources


def bench_manual_seeds(n: int, seed: int) -> list[int]:
    """The seeds of the ``n`` on-the-fly test manuals of run seed ``seed`` (BENCH_SEED_BASE)."""
    from legoeca.generate import split_of

    if not 1 <= n <= MAX_BENCH_SEEDS // 20:
        raise BenchError(f"--manuals must be between 1 and {MAX_BENCH_SEEDS // 20}, got {n}")
    if seed < 0:
        raise BenchError(f"--seed must be non-negative, got {seed}")
    first = BENCH_SEED_BASE + seed * MAX_BENCH_SEEDS
    out = []
    for candidate in range(first, first + MAX_BENCH_SEEDS):
        if split_of(candidate) == "test":
            out.append(candidate)
            if len(out) == n:
                return out
    raise BenchError(f"--manuals {n}: not enough test seeds for run seed {seed}")


def generated_manuals(n: int, seed: int, config: ManualConfig | None = None) -> list[Manual]:
    """``n`` procedural test manuals, disjoint from any training manual (pure in the seed)."""
    return [generate_manual(s, config) for s in bench_manual_seeds(n, seed)]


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


# ------------------------------------------------------------------------- tools


def make_tools(
    config: BenchConfig, renderer_factory: Callable[[int], Any] | None = None, assembler: Any = None
) -> Tools:
    """Build the renderer, assembler and corrector of a run in this process."""
    from benchmark.registry import build_assembler, build_corrector

    catalog = default_catalog()
    if renderer_factory is None:
        from legoeca.render.renderer import Renderer

        renderer = Renderer(config.image_size, config.image_size)
    else:
        renderer = renderer_factory(config.image_size)
    if assembler is None:
        assembler = build_assembler(config.assembler, renderer)
    elif callable(assembler) and not hasattr(assembler, "assemble"):
        assembler = assembler(renderer)
    env = CorrectorEnv(renderer=renderer, catalog=catalog, image_size=config.image_size)
    corrector = build_corrector(config.corrector, env)
    # closed in reverse order, so the renderer outlives what uses it
    owned = [o for o in (renderer, assembler, corrector) if o is not None]
    return Tools(renderer, assembler, corrector, catalog, owned)


# ------------------------------------------------------------------------- one manual


def _step_seed(run_seed: int, manual_seed: int, step: int, purpose: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([run_seed, manual_seed, step, purpose])


def manual_id(manual: Manual) -> str:
    """The ``manual`` column of the tables: the manual's seed."""
    return str(manual.seed)


def run_manual(manual: Manual, config: BenchConfig, tools: Tools) -> ManualResult:
    """Walk one manual's steps through both chains and return its rows and Chamfer distances."""
    from legoeca.scene import step_images

    t0, c0 = time.perf_counter(), time.process_time()
    manual = with_image_size(manual, config.image_size)
    noise = NoiseConfig.parse(config.noise)
    catalog = tools.catalog
    mid = manual_id(manual)
    clean_images = list(step_images(manual, tools.renderer, catalog))
    corrected = Assembly(catalog)
    alone = Assembly(catalog)
    rows: list[dict] = []
    for k, step in enumerate(manual.steps):
        rng = np.random.default_rng(_step_seed(config.seed, manual.seed, k, 1))
        noisy, _ = apply_noise(clean_images[k], rng, noise)
        parts = tuple(StepPart(p.part_id, p.color) for p in step.parts)
        asm = _assemble(tools.assembler, noisy, corrected, parts, manual)
        same_history = corrected.placements == alone.placements
        asm_alone = asm if same_history else _assemble(tools.assembler, noisy, alone, parts, manual)
        view_image = clean_images[k] if config.corrector_view == "clean" else noisy
        labels = match_and_label(catalog, step.parts, asm)
        view = _step_view(
            mid,
            k,
            view_image,
            manual,
            corrected,
            parts,
            asm,
            tools,
            int(_step_seed(config.seed, manual.seed, k, 2).generate_state(1)[0]),
        )
        if uses_ground_truth(tools.corrector):
            truth = StepTruth(
                tuple(lab.correct for lab in labels), tuple(lab.status for lab in labels)
            )
            decisions = tools.corrector.correct_with_truth(view, truth)
        else:
            decisions = tools.corrector.correct(view)
        statuses, cor = _check_decisions(decisions, len(parts), tools.corrector)
        cor_labels = match_and_label(catalog, step.parts, cor)
        alone_labels = (
            labels if asm_alone is asm else match_and_label(catalog, step.parts, asm_alone)
        )
        valid = _add_step(corrected, step.parts, cor)
        _add_step(alone, step.parts, asm_alone)
        for i, gt in enumerate(step.parts):
            rows.append(
                _row(
                    mid, k, i, gt, labels[i], statuses[i], cor_labels[i], alone_labels[i], valid[i]
                )
            )
    truth_shape = Assembly.from_placements(manual.placements, catalog, check=False)
    cd = _chamfer(truth_shape, alone, corrected, config)
    return ManualResult(
        mid,
        rows,
        cd,
        time.perf_counter() - t0,
        time.process_time() - c0,
        uses_ground_truth(tools.corrector),
    )


def _assemble(
    assembler: Any, image: np.ndarray, shape: Assembly, parts: tuple[StepPart, ...], manual: Manual
) -> list[Pose]:
    """The assembler's poses for a step, on a private copy of the shape, checked for shape."""
    poses = list(assembler.assemble(StepInput(image, shape.copy(), parts, manual.camera)))
    if len(poses) != len(parts) or not all(isinstance(p, Pose) for p in poses):
        raise BenchError(
            f"assembler {getattr(assembler, 'name', assembler)!r} returned "
            f"{len(poses)} poses for {len(parts)} parts (need one Pose each)"
        )
    return poses


def _step_view(
    mid: str,
    k: int,
    image: np.ndarray,
    manual: Manual,
    shape: Assembly,
    parts: tuple[StepPart, ...],
    asm: list[Pose],
    tools: Tools,
    seed: int,
) -> StepView:
    """What the corrector sees; optional inputs are computed only when it asks for them."""
    from legoeca.scene import scene_items

    needs = frozenset(getattr(tools.corrector, "needs", frozenset()))
    placed = [Placement(p.part_id, pose, p.color) for p, pose in zip(parts, asm, strict=True)]
    assembly_image = part_images = voxels = None
    if "assembly_image" in needs:
        items = scene_items(shape.placements + placed, tools.catalog)
        assembly_image = tools.renderer.render(
            items, manual.camera, color=True, masks=False, depth=False
        ).color
    if "part_images" in needs:
        part_images = tuple(
            tools.renderer.render_part(item, manual.camera).color
            for item in scene_items(placed, tools.catalog)
        )
    if "voxels" in needs:
        after = shape.copy()
        for p in placed:
            after.add(p, check=False)
        voxels = (shape.occupancy(), after.grid)
    view_parts = tuple(
        ViewPart(p.part_id, p.color, pose) for p, pose in zip(parts, asm, strict=True)
    )
    return StepView(
        mid,
        k,
        image,
        manual.camera,
        shape.copy(),
        view_parts,
        seed,
        assembly_image,
        part_images,
        voxels,
    )


def _check_decisions(decisions: Any, n: int, corrector: Any) -> tuple[list[str], list[Pose]]:
    """Validate a corrector's answer: n (status, Pose) pairs with known statuses."""
    name = getattr(corrector, "name", type(corrector).__name__)
    try:
        pairs = [tuple(d) for d in decisions]
    except TypeError:
        raise BenchError(f"corrector {name!r} must return a list of (status, pose)") from None
    if len(pairs) != n or any(len(p) != 2 for p in pairs):
        raise BenchError(f"corrector {name!r} returned {len(pairs)} decisions for {n} parts")
    statuses = [str(s) for s, _ in pairs]
    poses = [p for _, p in pairs]
    for s, p in zip(statuses, poses, strict=True):
        if s not in STATUSES:
            raise BenchError(
                f"corrector {name!r} returned status {s!r}, not one of {', '.join(STATUSES)}"
            )
        if not isinstance(p, Pose):
            raise BenchError(f"corrector {name!r} returned {p!r} instead of a Pose")
    return statuses, poses


def _add_step(shape: Assembly, truth: list[Placement], poses: list[Pose]) -> list[bool]:
    """Add a step's poses unchecked, in order; return whether each was a valid placement."""
    valid = []
    for gt, pose in zip(truth, poses, strict=True):
        valid.append(shape.check(gt.part_id, pose) is None)
        shape.add(Placement(gt.part_id, pose, gt.color), check=False)
    return valid


def _row(
    mid: str, k: int, i: int, gt: Placement, lab, pred_status: str, cor_lab, alone_lab, valid: bool
) -> dict:
    """One per_part.csv row (metrics.PER_PART_COLUMNS first, then the extra columns)."""
    row: dict[str, Any] = {"manual": mid, "step": k, "part": i, "part_id": gt.part_id}
    for who, pose in (("gt", lab.correct), ("asm", lab.predicted), ("cor", cor_lab.predicted)):
        row.update(
            {f"{who}_x": pose.x, f"{who}_y": pose.y, f"{who}_z": pose.z, f"{who}_yaw": pose.yaw}
        )
    row.update(
        {
            "asm_status": lab.status,
            "pred_status": pred_status,
            "asm_correct": int(lab.status == "correct"),
            "cor_correct": int(cor_lab.status == "correct"),
            "color": gt.color,
            "cor_status": cor_lab.status,
            "cor_valid": int(valid),
            "alone_x": alone_lab.predicted.x,
            "alone_y": alone_lab.predicted.y,
            "alone_z": alone_lab.predicted.z,
            "alone_yaw": alone_lab.predicted.yaw,
            "alone_status": alone_lab.status,
            "alone_correct": int(alone_lab.status == "correct"),
        }
    )
    return row


def _chamfer(
    truth: Assembly, alone: Assembly, corrected: Assembly, config: BenchConfig
) -> dict[str, float]:
    """Chamfer distance (x 1e5) of each chain's final shape to the ground-truth model.

    The ground truth is sampled with ``Assembly.surface_points`` (``points_per_part`` points
    per part, seeded with the run seed); part i of a predicted shape (same type as ground-truth
    part i) reuses ground-truth part i's samples moved to its predicted pose, so a part at
    exactly the true pose contributes identical points, which are not searched (exact)."""
    k = config.points_per_part
    gt = truth.surface_points(k, config.seed).reshape(len(truth.placements), k, 3)
    local = [
        (pts - p.pose.translation_ldu()) @ p.pose.rotation()
        for pts, p in zip(gt, truth.placements, strict=True)
    ]
    out = {"assembler": _cd(gt, local, truth.placements, alone.placements)}
    if corrected.placements == alone.placements:
        out["corrected"] = out["assembler"]
    else:
        out["corrected"] = _cd(gt, local, truth.placements, corrected.placements)
    return out


def _cd(
    gt: np.ndarray, local: list[np.ndarray], truth: list[Placement], predicted: list[Placement]
) -> float:
    """CD of one predicted shape; parts at exactly their true pose share the true samples."""
    if not predicted or not truth:
        return math.nan
    k = gt.shape[1]
    pred = np.concatenate(
        [
            pts @ p.pose.rotation().T + p.pose.translation_ldu()
            for pts, p in zip(local, predicted, strict=False)
        ]
    )
    same = np.array([a.pose == b.pose for a, b in zip(truth, predicted, strict=False)])
    twin_gt = np.zeros(len(truth), bool)
    twin_gt[: len(same)] = same
    for i in np.flatnonzero(same):  # moved there and back: use the true points bit for bit
        pred[i * k : (i + 1) * k] = gt[i]
    return chamfer_distance_twins(
        gt.reshape(-1, 3), pred, np.repeat(twin_gt, k), np.repeat(same, k)
    )


# ------------------------------------------------------------------------- many manuals


def _run_chunk(
    manuals: list[Manual],
    config: BenchConfig,
    assembler: Any = None,
    renderer_factory: Callable[[int], Any] | None = None,
) -> list[ManualResult]:
    """Run manuals in one process with one set of tools (a joblib task)."""
    tools = make_tools(config, renderer_factory, assembler)
    try:
        return [run_manual(m, config, tools) for m in manuals]
    finally:
        tools.close()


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
    renderer_factory: Callable[[int], Any] | None = None,
    executor: Any = None,
) -> list[ManualResult]:
    """Run every manual (in parallel over ``config.workers`` processes, or on the executor
    ``executor``, a :class:`legoeca.executors.ExecutorConfig`) and return the results in the
    order of ``manuals``; the output depends on neither the worker count nor the executor.

    ``assembler`` (a factory called with the renderer, or an instance; default: the one named
    in ``config.assembler``) and ``renderer_factory`` (image size -> renderer) are hooks for
    tests and programs; the CLI uses the names in ``config``.
    """
    from tqdm import tqdm

    manuals = list(manuals)
    if not manuals:
        raise BenchError("no manuals to run")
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
            tools = make_tools(config, renderer_factory, assembler)
            try:
                for m in manuals:
                    results.append(run_manual(m, config, tools))
                    bar.update(1)
            finally:
                tools.close()
        else:  # chunks of manuals on local processes or a Dask cluster, joined in order
            from legoeca.errors import UserError
            from legoeca.executors import ExecutorConfig, open_executor

            with open_executor(executor or ExecutorConfig(workers=config.workers)) as pool:
                chunks = _chunks(manuals, 4 * pool.workers)
                tasks = [(c, config, assembler, renderer_factory) for c in chunks]
                names = [f"manuals {manual_id(c[0])}..{manual_id(c[-1])}" for c in chunks]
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

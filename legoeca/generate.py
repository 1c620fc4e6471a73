"""Generate LEGO-ECA: the parallel, resumable runner that writes a dataset's shards.

`run_generate` writes shards of `shard_size` manuals (given, or a function of the manual count
only: `genconfig.default_shard_size`) in parallel (legoeca.executors: loky or
Dask; each task builds its own tools, `legoeca.tools`, and is the one writer of its shard), each
manual's records made by `legoeca.manual_records` (a pure function of config and index), so
the bytes of every shard depend on the seed and the config (`legoeca.genconfig`) only, never on
the worker count. A rerun keeps the shards whose checksum matches the manifest and redoes the
others; a complete dataset gets its card (`legoeca.card`).

Scale: the default ManualConfig averages about 27 steps, with 3-5 (mean 4) noisy copies each,
so 1429 manuals give about 1429 x 27 x 4 = 154k assembler answers before identical answers
are dropped; the paper's ~120k examples correspond to dropping about a fifth as duplicates.
The final summary extrapolates the run's own examples per manual to 1429 manuals.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from .assembly import STATUSES
from .card import write_card
from .configdiff import differing_keys
from .errors import UserError
from .executors import ExecutorConfig, open_executor
from .genconfig import PAPER_MANUALS, GenerateConfig, content_config
from .manual_records import generate_manual_records, open_worker
from .seeds import manual_seed
from .shards.manifest import Manifest, ShardEntry, legoeca_version, read_manifest
from .shards.schema import MANIFEST, SCHEMA_VERSION, SHARD_PATTERN, TEMP_SUFFIX
from .shards.writer import ShardWriter, sha256_file


class ManualFailed(RuntimeError):
    """Generating one manual failed: names the manual and the cause (the run stops)."""

    def __init__(self, index: int, seed: int, cause: str) -> None:
        super().__init__(index, seed, cause)
        self.index, self.seed, self.cause = index, seed, cause

    def __str__(self) -> str:
        return f"manual {self.index} (seed {self.seed}) failed: {self.cause}"


# ---------------------------------------------------------------------- one shard
def make_shard(
    config: GenerateConfig, shard: int, out_dir: Path, progress=None
) -> tuple[ShardEntry, dict[str, float]]:
    """Write shard `shard` (its manuals in index order) and return its manifest entry and the
    time spent per stage. `progress`, if given, gets `put(1)` after each manual."""
    out_dir = Path(out_dir)
    path = out_dir / SHARD_PATTERN.format(shard)
    attrs = {
        "shard": shard,
        "legoeca_version": legoeca_version(),
        "seed": config.seed,
        "config": json.dumps(config.content_dict(), sort_keys=True),
    }
    statuses = dict.fromkeys(STATUSES, 0)
    all_ok = 0
    indices = config.shard_manuals(shard)
    with open_worker(config) as worker, ShardWriter(path, attrs) as writer:
        for index in indices:
            try:
                rec = generate_manual_records(config, index, worker)
            except Exception as exc:  # the run must stop and say which manual and why
                seed = manual_seed(config.seed, index)
                raise ManualFailed(index, seed, f"{type(exc).__name__}: {exc}") from exc
            with worker.timed("write"):
                writer.add_manual(rec)
            for s in rec.steps:
                for ex in s.examples:
                    all_ok += ex.all_correct
                    for p in ex.parts:
                        statuses[p.status] += 1
            if progress is not None:
                progress.put(1)
        with worker.timed("write"):
            info = writer.close()
    entry = ShardEntry(
        shard,
        info.file,
        indices.start,
        info.manuals,
        info.steps,
        info.examples,
        info.sha256,
        statuses,
        all_ok,
    )
    return entry, dict(worker.timings)


# ---------------------------------------------------------------------- the run
@dataclass
class Summary:
    """What a run made: counts, status shares, time, and the shards it kept or redid."""

    manuals: int
    steps: int
    examples: int
    statuses: dict[str, int]
    all_correct: int
    seconds: float
    kept: list[int]
    made: list[int]
    timings: dict[str, float]
    out_dir: Path
    examples_made: int = 0  # examples in the shards this run made (not the kept ones)

    def format(self) -> str:
        parts = sum(self.statuses.values()) or 1
        shares = ", ".join(f"{s} {100 * self.statuses.get(s, 0) / parts:.1f}%" for s in STATUSES)
        per_manual = self.examples / max(self.manuals, 1)
        rate = self.examples_made / max(self.seconds, 1e-9)
        lines = [
            f"{self.out_dir}: {self.manuals} manuals, {self.steps} steps, {self.examples} "
            f"examples ({self.examples / max(self.steps, 1):.2f} per step, "
            f"{100 * self.all_correct / max(self.examples, 1):.1f}% all correct)",
            f"part statuses: {shares}",
            f"time {self.seconds:.1f} s ({rate:.2f} examples/s); shards made "
            f"{len(self.made)}, kept {len(self.kept)}",
            f"scale: {per_manual:.1f} examples per manual -> about "
            f"{per_manual * PAPER_MANUALS / 1000:.0f}k at --manuals {PAPER_MANUALS} "
            "(paper: ~120k)",
        ]
        return "\n".join(lines)


def _prepare_out_dir(out_dir: Path) -> None:
    """Create the folder and prove it is writable; UserError otherwise."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / (".write-test" + TEMP_SUFFIX)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UserError(f"cannot write to {out_dir}: {exc.strerror or exc}") from None


def recorded_shard_size(out_dir: Path | str) -> int | None:
    """The shard size the dataset in `out_dir` was made with, None when it holds none: a run
    without ``--shard-size`` resumes a folder with its recorded size, so a dataset made under
    another default still resumes (docs/reference/shards.md, "Shard size")."""
    if not (Path(out_dir) / MANIFEST).is_file():
        return None
    size = read_manifest(Path(out_dir)).config.get("shard_size")
    # anything but a size leaves the default, and the resume check names the difference
    return size if type(size) is int and size >= 1 else None


def _resume_plan(config: GenerateConfig, out_dir: Path, log: Callable[[str], None]) -> Manifest:
    """The manifest to continue from: finished shards whose bytes still match are kept."""
    fresh = Manifest(config.to_dict(), config.seed, config.n_shards)
    if not (out_dir / MANIFEST).exists():
        return fresh
    old = read_manifest(out_dir)
    if old.schema_version != SCHEMA_VERSION:
        raise UserError(
            f"{out_dir} holds a dataset of schema version {old.schema_version}, this legoeca "
            f"writes {SCHEMA_VERSION}; use a new --out or empty it"
        )
    diff = differing_keys(content_config(old.config), config.content_dict())
    if diff or old.seed != config.seed:
        raise UserError(
            f"{out_dir} holds a dataset made with another config "
            f"({', '.join(diff) or 'seed'} differ); use a new --out or empty it"
        )
    kept, redo = [], []
    for e in sorted(old.shards, key=lambda s: s.index):
        path = out_dir / e.file
        if e.index < config.n_shards and path.is_file() and sha256_file(path) == e.sha256:
            kept.append(e)
        else:
            redo.append(e.index)
    fresh.shards = kept
    todo = config.n_shards - len(kept)
    log(
        f"resuming {out_dir}: keeping {len(kept)} complete shards, "
        f"making {todo} ({len(redo)} of them damaged or missing: {redo})"
        if redo
        else f"resuming {out_dir}: keeping {len(kept)} complete shards, making {todo}"
    )
    return fresh


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def run_generate(
    config: GenerateConfig,
    out_dir: Path | str,
    progress: bool = True,
    log: Callable[[str], None] = _stderr,
    executor: ExecutorConfig | None = None,
    shard_index: int = 0,
    shard_count: int = 1,
) -> Summary:
    """Generate (or finish) the dataset in `out_dir`; return the summary of what it holds.

    `executor` says where the shard tasks run (default: `config.workers` local processes;
    docs/guide/cluster.md). With `shard_count` K > 1 this run makes only shards `shard_index`,
    `shard_index` + K, … (one job of an array); `legoeca merge` joins the parts."""
    if shard_count < 1 or not 0 <= shard_index < shard_count:
        raise UserError(
            f"--shard-index {shard_index} --shard-count {shard_count}: need "
            "0 <= shard index < shard count"
        )
    executor = executor or ExecutorConfig(workers=config.workers)
    shown_dir = Path(out_dir)
    out_dir = shown_dir.resolve()  # workers may run elsewhere, in another folder
    _prepare_out_dir(out_dir)
    manifest = _resume_plan(config, out_dir, log)
    for stale in out_dir.glob("*" + TEMP_SUFFIX):
        stale.unlink()
    manifest.write(out_dir)
    done = {e.index for e in manifest.shards}
    mine = range(shard_index, config.n_shards, shard_count)
    todo = [s for s in mine if s not in done]
    if todo:
        from .render import select_backend

        # decide the GL backend once, here: workers inherit PYOPENGL_PLATFORM (and the config)
        config = replace(config, backend=select_backend(config.backend))
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    made_examples = 0
    total = sum(len(config.shard_manuals(s)) for s in mine)
    kept_manuals = sum(e.manuals for e in manifest.shards if e.index in mine)
    with (
        open_executor(executor) if todo else contextlib.nullcontext() as pool,
        _progress_queue(pool, total, kept_manuals, progress and bool(todo)) as queue,
    ):
        tasks = [(make_shard, config, s, out_dir, queue) for s in todo]
        names = [f"shard {s} ({SHARD_PATTERN.format(s)})" for s in todo]
        results = pool.map_unordered(_shard_task, tasks, names, _FINAL, log) if todo else ()
        for _, (entry, t) in results:
            manifest.shards.append(entry)
            manifest.write(out_dir)
            made_examples += entry.examples
            for k, v in t.items():
                timings[k] = timings.get(k, 0.0) + v
    if manifest.complete:  # the card describes a whole dataset (docs/reference/shards.md)
        write_card(out_dir, manifest)
    statuses = dict.fromkeys(STATUSES, 0)
    for e in manifest.shards:
        for k, v in e.statuses.items():
            statuses[k] += v
    return Summary(
        manuals=sum(e.manuals for e in manifest.shards),
        steps=sum(e.steps for e in manifest.shards),
        examples=manifest.examples,
        statuses=statuses,
        all_correct=sum(e.all_correct for e in manifest.shards),
        seconds=time.perf_counter() - t0,
        kept=sorted(done),
        made=sorted(todo),
        timings=timings,
        out_dir=shown_dir,
        examples_made=made_examples,
    )


# a failure of these kinds is the same on every try: the run stops at once
_FINAL = (ManualFailed, UserError)


def _shard_task(make: Callable, config: GenerateConfig, shard: int, out_dir: Path, progress):
    """`make(config, shard, out_dir, progress)` in a worker, once it is clear that the worker
    sees the run's folder: shards are written where the run's manifest is (a filesystem the
    client and every worker share, docs/guide/cluster.md)."""
    if not (out_dir / MANIFEST).is_file():
        raise UserError(
            f"worker on {socket.gethostname()} cannot see {out_dir / MANIFEST}: the output "
            "folder must be on a filesystem shared by every worker"
        )
    return make(config, shard, out_dir, progress)


@contextlib.contextmanager
def _progress_queue(pool, total: int, initial: int, show: bool):
    """A queue workers `put(1)` into after each manual (the executor's kind: on Dask it works
    across machines), drained into a tqdm bar by a thread. A retried shard's manuals are
    counted again, so the bar stops at `total`."""
    if not show:
        yield None
        return
    from tqdm import tqdm

    with pool.queue() as queue:
        bar = tqdm(
            total=total,
            initial=initial,
            unit="manual",
            desc="generate",
            file=sys.stderr,
            dynamic_ncols=True,
        )

        def drain() -> None:
            while queue.get() is not None:
                if bar.n < total:
                    bar.update(1)

        thread = threading.Thread(target=drain, daemon=True)
        thread.start()
        try:
            yield queue
        finally:
            queue.put(None)
            thread.join(timeout=5)
            bar.close()


def default_workers() -> int:
    """One worker per CPU core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)

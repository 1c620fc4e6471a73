"""The executors' cost on this machine (for `make perf`, not a test): the same N manuals at the
paper's defaults (512² images, default assembler and noise) made three ways, interleaved:

- `local`: loky, 2 workers;
- `dask-local`: a Dask LocalCluster of 2 worker processes (started inside the timed run);
- `array`: 2 jobs of a job array (`--shard-index I --shard-count 2`, 1 worker each, two
  processes at once) and `legoeca merge`.

Every wall time includes starting the workers (loky's pool is shut down after each local run,
so it starts cold like the others). All three must give the same shards. Prints each wall time
and the ratios to `local`; the Dask overhead target is under 1.1x.
PERF_MANUALS (default 4), PERF_ROUNDS (default 1).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from legoeca.executors import ExecutorConfig
from legoeca.genconfig import GenerateConfig
from legoeca.generate import run_generate
from legoeca.shards.merge import merge_parts

N = int(os.environ.get("PERF_MANUALS", 4))
ROUNDS = int(os.environ.get("PERF_ROUNDS", 1))
WORKERS = 2
SHARD = max(1, N // (2 * WORKERS))  # a few shards per worker, so the load balances


def quiet(_: str) -> None:
    pass


def config(manuals: int = N, shard_size: int = SHARD) -> GenerateConfig:
    return GenerateConfig(manuals=manuals, seed=0, shard_size=shard_size, workers=WORKERS)


def digests(folder: Path) -> dict[str, str]:
    m = json.loads((folder / "manifest.json").read_text())
    return {s["file"]: s["sha256"] for s in m["shards"]}


def run_local(out: Path, cfg: GenerateConfig | None = None) -> None:
    from joblib.externals.loky import get_reusable_executor

    run_generate(cfg or config(), out, progress=False, log=quiet)
    get_reusable_executor().shutdown(wait=True)


def run_dask(out: Path) -> None:
    pool = ExecutorConfig("dask-local", workers=WORKERS)
    run_generate(config(), out, progress=False, log=quiet, executor=pool)


def run_array(out: Path) -> None:
    parts = [out.parent / f"{out.name}-part-{i}" for i in range(WORKERS)]
    jobs = [
        subprocess.Popen(
            [sys.executable, "-m", "legoeca.cli", "generate", "--manuals", str(N)]
            + ["--seed", "0", "--shard-size", str(SHARD), "--workers", "1", "--no-progress"]
            + ["--out", str(p), "--shard-index", str(i), "--shard-count", str(WORKERS)],
            stdout=subprocess.DEVNULL,
        )
        for i, p in enumerate(parts)
    ]
    for job in jobs:
        if job.wait() != 0:
            raise SystemExit(f"a job of the array failed (exit {job.returncode})")
    merge_parts(out, parts)


def interleaved(variants: dict, rounds: int, tmp: Path) -> dict[str, list[float]]:
    """Each variant's wall times over `rounds` rounds, the order rotated every round; every
    variant must make the same shards."""
    times: dict[str, list[float]] = {k: [] for k in variants}
    names = list(variants)
    reference = None
    for r in range(rounds):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            out = tmp / f"{name}-{r}"
            t0 = time.perf_counter()
            variants[name](out)
            times[name].append(time.perf_counter() - t0)
            got = digests(out)
            reference = reference or got
            if got != reference:
                raise SystemExit(f"{name} made other shards than the first variant")
            print(f"round {r}: {name:<10} {times[name][-1]:7.1f} s", flush=True)
    return times


def main() -> None:
    from legoeca.render import select_backend

    select_backend(None)  # probe once; every variant and its workers inherit the choice
    variants = {"local": run_local, "dask-local": run_dask, "array": run_array}
    with tempfile.TemporaryDirectory() as tmp:
        times = interleaved(variants, ROUNDS, Path(tmp))
    best = {k: min(v) for k, v in times.items()}
    print(
        f"{N} manuals (shard size {SHARD}), {WORKERS} workers, best of {ROUNDS}: "
        + ", ".join(f"{k} {v:.1f} s" for k, v in best.items())
    )
    print(
        f"dask-local / local = {best['dask-local'] / best['local']:.3f}x (target < 1.1x); "
        f"array+merge / local = {best['array'] / best['local']:.3f}x; identical shards: yes"
    )


if __name__ == "__main__":
    main()

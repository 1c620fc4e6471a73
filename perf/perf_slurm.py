"""SLURM's cost on this machine (for `make perf`, not a test): a loopback single-node SLURM
started by scripts/cluster-up.sh (its start-up timed), the start-up of `--executor slurm` alone
(submit 2 worker jobs, wait until both workers joined, close), then the same N manuals at the
paper's defaults made three ways, interleaved over PERF_ROUNDS rounds:

- `local`: loky, 2 workers;
- `slurm`: `--executor slurm`, 2 worker jobs (dask-jobqueue), started inside the timed run;
- `array`: `sbatch --array=0-1 --wait` of `legoeca generate --shard-index I --shard-count 2`
  (1 worker each), then `legoeca merge`.

All three must give the same shards. Prints each wall time, the best one's ratio to `local` and
the wall time per shard; the cluster is stopped by scripts/cluster-down.sh at the end, whatever
happens. PERF_MANUALS (default 4), PERF_SHARD (manuals per shard, default 1), PERF_ROUNDS
(default 2).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import perf_executors
from perf_executors import WORKERS, quiet

from legoeca.executors import ExecutorConfig
from legoeca.genconfig import GenerateConfig
from legoeca.generate import run_generate
from legoeca.shards.merge import merge_parts

ROOT = Path(__file__).resolve().parent.parent
N = int(os.environ.get("PERF_MANUALS", 4))
SHARD = int(os.environ.get("PERF_SHARD", 1))
ROUNDS = int(os.environ.get("PERF_ROUNDS", 2))


def config() -> GenerateConfig:
    return perf_executors.config(N, SHARD)


def run_local(out: Path) -> None:
    perf_executors.run_local(out, config())


def run_slurm(out: Path) -> None:
    pool = ExecutorConfig("slurm", workers=WORKERS)
    run_generate(config(), out, progress=False, log=quiet, executor=pool)


def slurm_startup() -> tuple[float, float]:
    """Seconds to submit the worker jobs until both workers joined; seconds to close."""
    from legoeca.executors import open_executor

    t0 = time.perf_counter()
    with open_executor(ExecutorConfig("slurm", workers=WORKERS)) as pool:
        pool.client.wait_for_workers(WORKERS, timeout=120)
        t1 = time.perf_counter()
    return t1 - t0, time.perf_counter() - t1


def run_array(out: Path) -> None:
    parts = out.parent / f"{out.name}-parts"
    job = [sys.executable, "-m", "legoeca.cli", "generate", "--manuals", str(N), "--seed", "0"]
    job += ["--shard-size", str(SHARD), "--workers", "1", "--no-progress"]
    job += ["--shard-count", str(WORKERS)]
    script = out.parent / f"{out.name}.sh"
    script.write_text(
        f"#!/bin/sh\n#SBATCH --array=0-{WORKERS - 1} --cpus-per-task=1 "
        f"--output={out.parent}/{out.name}-%a.log\n"
        f'{shlex.join(job)} --shard-index $SLURM_ARRAY_TASK_ID --out "{parts}/part-'
        '$SLURM_ARRAY_TASK_ID"\n'
    )
    subprocess.run(["sbatch", "--wait", "--quiet", str(script)], check=True)
    merge_parts(out, sorted(parts.iterdir()))


def main() -> None:
    import shutil

    import dask

    if shutil.which("slurmctld") is None:
        print("perf_slurm: skipped, SLURM is not installed (make cluster-deps)")
        return

    from legoeca.render import select_backend

    select_backend(None)  # probe once; every variant and its workers inherit the choice
    with tempfile.TemporaryDirectory() as tmp:
        state = Path(tmp) / "cluster"
        env = dict(os.environ, CLUSTER_DIR=str(state))
        t0 = time.perf_counter()
        subprocess.run([ROOT / "scripts" / "cluster-up.sh"], env=env, check=True)
        print(f"cluster-up: {time.perf_counter() - t0:.1f} s (the script, until the node is idle)")
        os.environ["SLURM_CONF"] = str(state / "slurm.conf")
        settings = {
            "jobqueue.slurm.scheduler-options": {"host": "127.0.0.1"},
            "jobqueue.slurm.log-directory": str(state / "jobs"),
        }
        variants = {"local": run_local, "slurm": run_slurm, "array": run_array}
        try:
            with dask.config.set(settings):
                for _ in range(3):
                    up, close = slurm_startup()
                    print(
                        f"--executor slurm: 2 workers joined {up:.1f} s after the start, "
                        f"closed in {close:.1f} s",
                        flush=True,
                    )
                times = perf_executors.interleaved(variants, ROUNDS, Path(tmp))
        finally:
            subprocess.run([ROOT / "scripts" / "cluster-down.sh"], env=env, check=False)
    shards = N // SHARD + (N % SHARD > 0)
    best = {k: min(v) for k, v in times.items()}
    print(
        f"{N} manuals in {shards} shards of {SHARD}, {WORKERS} workers, best of {ROUNDS}; "
        "identical shards: yes"
    )
    for name, t in best.items():
        print(
            f"{name:<6} {t:7.1f} s  {t / best['local']:.3f}x local  "
            f"{t / shards:5.1f} s wall per shard ({t * WORKERS / shards:5.1f} worker-s per shard)"
        )


if __name__ == "__main__":
    main()

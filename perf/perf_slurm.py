"""SLURM's cost on this machine (for `make perf`, not a test): a loopback single-node SLURM
started by scripts/cluster-up.sh (its start-up timed), then the same N manuals at the paper's
defaults made three ways:

- `local`: loky, 2 workers;
- `slurm`: `--executor slurm`, 2 worker jobs (dask-jobqueue), started inside the timed run;
- `array`: `sbatch --array=0-1 --wait` of `legoeca generate --shard-index I --shard-count 2`
  (1 worker each), then `legoeca merge`.

All three must give the same shards. Prints each wall time, its ratio to `local` and the wall
time per shard; the cluster is stopped by scripts/cluster-down.sh at the end, whatever happens.
PERF_MANUALS (default 8), PERF_SHARD (manuals per shard, default 2).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from legoeca.executors import ExecutorConfig
from legoeca.generate import GenerateConfig, run_generate
from legoeca.shards.merge import merge_parts

ROOT = Path(__file__).resolve().parent.parent
N = int(os.environ.get("PERF_MANUALS", 8))
SHARD = int(os.environ.get("PERF_SHARD", 2))
WORKERS = 2


def quiet(_: str) -> None:
    pass


def config() -> GenerateConfig:
    return GenerateConfig(manuals=N, seed=0, shard_size=SHARD, workers=WORKERS)


def digests(folder: Path) -> dict[str, str]:
    m = json.loads((folder / "manifest.json").read_text())
    return {s["file"]: s["sha256"] for s in m["shards"]}


def run_local(out: Path) -> None:
    from joblib.externals.loky import get_reusable_executor

    run_generate(config(), out, progress=False, log=quiet)
    get_reusable_executor().shutdown(wait=True)


def run_slurm(out: Path) -> None:
    pool = ExecutorConfig("slurm", workers=WORKERS)
    run_generate(config(), out, progress=False, log=quiet, executor=pool)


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
        try:
            times: dict[str, float] = {}
            reference = None
            with dask.config.set(settings):
                for name, run in (("local", run_local), ("slurm", run_slurm), ("array", run_array)):
                    out = Path(tmp) / name
                    t = time.perf_counter()
                    run(out)
                    times[name] = time.perf_counter() - t
                    got = digests(out)
                    reference = reference or got
                    if got != reference:
                        raise SystemExit(f"{name} made other shards than local")
                    print(f"{name:<6} {times[name]:7.1f} s", flush=True)
        finally:
            subprocess.run([ROOT / "scripts" / "cluster-down.sh"], env=env, check=False)
    shards = len(reference)
    print(f"{N} manuals in {shards} shards of {SHARD}, {WORKERS} workers; identical shards: yes")
    for name, t in times.items():
        print(
            f"{name:<6} {t:7.1f} s  {t / times['local']:.3f}x local  "
            f"{t / shards:5.1f} s wall per shard ({t * WORKERS / shards:5.1f} worker-s per shard)"
        )


if __name__ == "__main__":
    main()

"""A small run on every worker (for `make perf`, not a test): `legoeca generate --manuals N
--workers W` with the shard size of the code before (`--shard-size 16`, one shard for 8 manuals)
against today's default (one 32nd of the manuals: 8 shards of 1; docs/reference/shards.md,
"Shard size"), in turns in one run. For each: wall seconds, CPU seconds of the whole process
tree (sampled from /proc, so loky's workers count even when nobody waits for them), CPU over
wall (W busy workers give about W), the shards made, and the load average before and after
(on a shared machine CPU over wall is capped by the share the others leave, so the CPU by
process is printed too: the processes with at least a fifth of the CPU are the busy ones).

    python perf/perf_small_run.py --manuals 8 --workers 2 --out /tmp/psr
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LEGOECA = Path(sys.executable).with_name("legoeca")
TICK = os.sysconf("SC_CLK_TCK")


def tree_cpu(root: int) -> dict[int, float]:
    """CPU seconds (user + system) of `root` and every process below it, by pid."""
    stats: dict[int, tuple[int, float]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        # after the name: state ppid ... utime (14th field of stat) stime (15th)
        stats[int(entry.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / TICK)
    below, todo = {}, [root]
    while todo:
        pid = todo.pop()
        if pid in stats:
            below[pid] = stats[pid][1]
            todo += [p for p, (parent, _) in stats.items() if parent == pid]
    return below


def run(args: list[str], out: Path) -> dict:
    """One generate run: wall, CPU of its process tree, shards made, load before and after."""
    shutil.rmtree(out, ignore_errors=True)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(LEGOECA), "generate", *args, "--out", str(out), "--no-progress"])
    seen: dict[int, float] = {}
    while proc.poll() is None:
        seen.update(tree_cpu(proc.pid))
        time.sleep(0.2)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"legoeca generate {' '.join(args)} failed ({proc.returncode})")
    manifest = json.loads((out / "manifest.json").read_text())
    cpu = sum(seen.values())
    # CPU by process, largest first: the busy workers show whatever share the machine leaves
    by_process = sorted((round(v, 1) for v in seen.values()), reverse=True)
    return {
        "args": args,
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "cpu_over_wall": round(cpu / wall, 3),
        "processes": len(seen),
        "cpu_by_process": by_process,
        "busy_processes": sum(v >= 0.2 * cpu for v in by_process),
        "shard_size": manifest["config"]["shard_size"],
        "shards": len(manifest["shards"]),
        "load_before": [round(v, 2) for v in load0],
        "load_after": [round(v, 2) for v in os.getloadavg()],
        "sha256": sorted(s["sha256"] for s in manifest["shards"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manuals", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1, help="old/new pairs, in turns")
    ap.add_argument("--out", type=Path, default=None, help="[default: a temporary folder]")
    a = ap.parse_args()
    if a.out is None:
        with tempfile.TemporaryDirectory(prefix="perf-small-run-") as tmp:
            a.out = Path(tmp)
            measure(a)
    else:
        measure(a)


def measure(a: argparse.Namespace) -> None:
    """The old/new pairs of `a`, printed and written to ``a.out/perf_small_run.json``."""
    base = ["--manuals", str(a.manuals), "--workers", str(a.workers), "--seed", str(a.seed)]
    rows = []
    for r in range(a.repeats):
        for name, extra in (("old: --shard-size 16", ["--shard-size", "16"]), ("new: default", [])):
            row = {"run": name, "repeat": r, **run(base + extra, a.out / f"data-{r}-{len(rows)}")}
            rows.append(row)
            print(
                f"{name:22s} shards {row['shards']:2d} (size {row['shard_size']:2d}) "
                f"wall {row['wall_s']:7.1f} s  cpu {row['cpu_s']:7.1f} s  "
                f"cpu/wall {row['cpu_over_wall']:.2f}  load {row['load_before'][0]:.1f}"
                f"->{row['load_after'][0]:.1f}  busy {row['busy_processes']} "
                f"(cpu s by process {row['cpu_by_process'][:4]})",
                flush=True,
            )
    (a.out / "perf_small_run.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

"""Manuals against their step range (for `make perf`, not a test): generate N manuals at the
default ManualConfig and count those below ``min_steps`` (docs/reference/conventions.md §6).

For each seed (``manual_seed(master, i)``, a dataset's manuals): the steps made, the CPU
seconds, and a sha256 of the manual's JSON, so two runs (before and after a change) can be
compared manual by manual with ``--compare``. Prints a summary; ``--out`` keeps the rows.

    python perf/perf_manual_steps.py --manuals 1000 --out /tmp/steps.json
    python perf/perf_manual_steps.py --manuals 1000 --out /tmp/new.json --compare /tmp/old.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from legoeca.manual import ManualConfig, generate_manual
from legoeca.seeds import manual_seed


def one(seed: int) -> dict:
    t0 = time.process_time()
    manual = generate_manual(seed, ManualConfig())
    return {
        "seed": seed,
        "steps": len(manual.steps),
        "sha256": hashlib.sha256(manual.to_json().encode()).hexdigest(),
        "cpu_s": round(time.process_time() - t0, 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manuals", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="master seed: manual_seed(seed, i)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="JSON of rows [default: none]")
    ap.add_argument("--compare", type=Path, help="an earlier run's JSON: which manuals changed")
    a = ap.parse_args()
    seeds = [manual_seed(a.seed, i) for i in range(a.manuals)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(one, seeds, chunksize=8))
    wall = time.perf_counter() - t0
    low = [r for r in rows if r["steps"] < ManualConfig().min_steps]
    if a.out:
        a.out.write_text(json.dumps(rows, indent=0))
    print(
        f"{len(rows)} manuals (master seed {a.seed}) in {wall:.1f} s wall, "
        f"{sum(r['cpu_s'] for r in rows):.1f} CPU s; below min_steps "
        f"{ManualConfig().min_steps}: {len(low)} {[(r['seed'], r['steps']) for r in low]}"
    )
    if a.compare:
        old = {r["seed"]: r for r in json.loads(a.compare.read_text())}
        changed = [r for r in rows if r["seed"] in old and old[r["seed"]]["sha256"] != r["sha256"]]
        print(
            f"changed against {a.compare}: {len(changed)} of {len(rows)}; were "
            f"{sorted(old[r['seed']]['steps'] for r in changed)} steps, now "
            f"{sorted(r['steps'] for r in changed)}"
        )


if __name__ == "__main__":
    main()

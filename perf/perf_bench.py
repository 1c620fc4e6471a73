"""Seconds per manual of `legoeca-bench run` with identity and render-compare (`make perf`).

Runs a few generated test manuals (default generator settings, the default assembler, the
default 512 x 512 images and 10,000 points per part) in one process, per corrector, and prints
wall and CPU seconds per manual. The last line projects the paper's 150 test manuals with the
identity corrector over all cores of this machine; the target is 15 minutes on 2 cores.
CPU seconds are reported too because wall time suffers when other work shares the cores.
Projections scale the measured time per step to the generator's mean manual length (27 steps)
when the sample's manuals are shorter, so a short sample does not flatter them.
"""

from __future__ import annotations

import argparse
import os
import time

from benchmark.config import BenchConfig
from benchmark.runner import run_benchmark
from benchmark.sources import generated_manuals
from legoeca.manual import ManualConfig

TARGET_S = 15 * 60
PAPER_MANUALS = 150


def measure(corrector: str, manuals: list, workers: int) -> tuple[float, float]:
    """(wall, cpu) seconds per manual of one corrector on these manuals."""
    config = BenchConfig(corrector=corrector, workers=workers)
    t0 = time.perf_counter()
    results = run_benchmark(manuals, config, progress=False)
    wall = (time.perf_counter() - t0) / len(manuals)
    cpu = sum(r.cpu_seconds for r in results) / len(manuals)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manuals", type=int, default=3, help="manuals per corrector")
    parser.add_argument("--seed", type=int, default=100, help="seed of the generated manuals")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    manuals = generated_manuals(args.manuals, args.seed)
    steps = sum(len(m.steps) for m in manuals) / len(manuals)
    print(f"{len(manuals)} manuals, {steps:.1f} steps each on average, {cores} cores")
    timings = {}
    for corrector in ("identity", "render-compare"):
        wall, cpu = measure(corrector, manuals, workers=1)
        timings[corrector] = (wall, cpu)
        print(
            f"{corrector:<15} {wall:6.1f} s/manual wall  {cpu:6.1f} s/manual CPU  "
            f"({wall / steps:.2f} s/step)"
        )
    for corrector, (wall, _cpu) in timings.items():
        if corrector != "identity":
            scale = max(ManualConfig().mean_steps / steps, 1.0)
            print(
                f"projection, {PAPER_MANUALS} manuals with {corrector} on {cores} cores: "
                f"{PAPER_MANUALS * wall * scale / cores / 60:.1f} min"
            )
    wall, cpu = timings["identity"]
    # per step, times the generator's mean manual length, so a short sample does not flatter
    scale = max(ManualConfig().mean_steps / steps, 1.0)
    wall, cpu = wall * scale, cpu * scale
    projected = PAPER_MANUALS * wall / cores
    verdict = "within" if projected <= TARGET_S else "OVER"
    print(
        f"projection, {PAPER_MANUALS} manuals with identity on {cores} cores: "
        f"{projected / 60:.1f} min wall ({PAPER_MANUALS * cpu / cores / 60:.1f} min from CPU "
        f"time), {verdict} the {TARGET_S // 60} min target"
    )


if __name__ == "__main__":
    main()

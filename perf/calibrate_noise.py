"""Calibrate the benchmark's default noise: noise sigma against the assembler-alone row.

The benchmark's default noise should put the assembler-alone row (setwise, on on-the-fly test
manuals) where the paper's MEPNet row is: component accuracy 38.58 %, step accuracy 28.66 %,
MTC 66.46 % (docs/reference/protocol.md, "Calibration"). This script prints that curve: for each
sigma it runs the `identity` corrector (whose row is the assembler's) on the same manuals and
reports the three metrics. A sigma is written as `--noise` writes it: a number, a uniform range
`A-B` drawn per step, or equiprobable levels `A/B/C` (docs/reference/protocol.md, "Noise"). Tune on
one run
seed, then check the chosen sigma on another:

    python perf/calibrate_noise.py --sigmas 0,40,20-70,0/80 --manuals 12 --seed 101
    python perf/calibrate_noise.py --sigmas 60 --manuals 30 --seed 0
    python perf/calibrate_noise.py --sigmas 40 --manuals 16 --seed 101 --track unseen
    python perf/calibrate_noise.py --sigmas 0/250,0-100 --per manual --manuals 150 --seed 2

``--per manual`` draws one sigma per manual, stratified over the manuals (the benchmark's
default, docs/notes/2026-12-calibration-3.md).

``--track`` measures another track's assembler row (docs/reference/tracks.md).

The Chamfer distance is not part of the row being calibrated, so it is computed from few points
(``--points``) to save time; every other setting is the benchmark's default.
"""

from __future__ import annotations

import argparse
import json
import time

from benchmark.config import BenchConfig
from benchmark.metrics import component_accuracy, mtc, step_accuracy
from benchmark.runner import results_table, run_benchmark
from benchmark.tracks import get_track

#: the paper's MEPNet rows: LEGO-ECA's test set (eca, style) and Synthetic-LEGO (unseen)
PAPER_ROWS = {
    "eca": {"component": 0.3858, "step": 0.2866, "mtc": 0.6646},
    "unseen": {"component": 0.3370, "step": 0.2494, "mtc": 0.6980},
}


def assembler_row(
    manuals: list,
    sigma: str,
    seed: int,
    workers: int,
    points: int,
    track: str = "eca",
    per: str = "step",
) -> dict:
    """The assembler-alone metrics of one noise sigma (`--noise`'s sigma text, drawn per step or
    once per manual) on these manuals."""
    config = BenchConfig(
        corrector="identity",
        track=track,
        noise=f"gaussian:sigma={sigma},per={per}",
        seed=seed,
        workers=workers,
        points_per_part=points,
        isolation="in-process",  # identity is built in and trusted; saves a sandbox start
    )
    t0 = time.perf_counter()
    df = results_table(run_benchmark(manuals, config, progress=False))
    return {
        "sigma": sigma,
        "component": component_accuracy(df["alone_correct"]),
        "step": step_accuracy(df, "alone_correct"),
        "mtc": mtc(df, "alone_correct"),
        "parts": len(df),
        "seconds": time.perf_counter() - t0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sigmas", default="0,40,80,120,160", help="comma-separated sigmas: S, A-B or A/B/C"
    )
    parser.add_argument("--manuals", type=int, default=12, help="test manuals per sigma")
    parser.add_argument("--seed", type=int, default=101, help="benchmark run seed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--points", type=int, default=16, help="CD points per part (unused)")
    parser.add_argument("--track", default="eca", help="benchmark track (benchmark.tracks)")
    parser.add_argument(
        "--per", default="step", choices=("step", "manual"), help="one sigma per step or manual"
    )
    parser.add_argument("--json", default=None, help="also write the curve to this file")
    args = parser.parse_args()
    track = get_track(args.track)
    manuals = track.generated(args.manuals, args.seed, track.generator_config(None, None))
    steps = sum(len(m.steps) for m in manuals)
    print(
        f"{len(manuals)} manuals ({steps} steps), run seed {args.seed}, track {track.name}, "
        f"one sigma per {args.per}"
    )
    print(f"{'sigma':>9} {'component':>10} {'step':>8} {'MTC':>8} {'parts':>6} {'s':>6}")
    paper = PAPER_ROWS.get(track.name, PAPER_ROWS["eca"])
    print(
        f"{'paper':>9} {100 * paper['component']:9.2f}% {100 * paper['step']:7.2f}% "
        f"{100 * paper['mtc']:7.2f}%"
    )
    curve = []
    for sigma in (s.strip() for s in args.sigmas.split(",")):
        row = assembler_row(
            manuals, sigma, args.seed, args.workers, args.points, track.name, args.per
        )
        curve.append(row)
        print(
            f"{sigma:>9} {100 * row['component']:9.2f}% {100 * row['step']:7.2f}% "
            f"{100 * row['mtc']:7.2f}% {row['parts']:6d} {row['seconds']:6.0f}",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"seed": args.seed, "manuals": len(manuals), "curve": curve}, fh, indent=1)


if __name__ == "__main__":
    main()

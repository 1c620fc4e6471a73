"""One corrector's Table 1 rows on several tracks, on a few manuals (docs/reference/tracks.md).

For a quick look at how far a corrector falls between tracks, without the run folders:

    python perf/track_rows.py render-compare --tracks eca,style --manuals 5 --seed 1
    python perf/track_rows.py render-compare --tracks style -o compare=rgb --manuals 5 --seed 1

Every setting but the Chamfer distance's point count (``--points``) is the benchmark's default;
the corrector runs in this process (``--isolation in-process``), so use built-in correctors.
"""

from __future__ import annotations

import argparse
import time

from benchmark.config import BenchConfig
from benchmark.errors import BenchError
from benchmark.registry import corrector_options
from benchmark.runner import run_benchmark, run_metrics
from benchmark.tracks import get_track
from legoeca.plugins import parse_pairs

COLUMNS = ("component_acc", "step_acc", "mtc", "cr", "mpr")


def track_rows(
    corrector: str,
    track: str,
    manuals: int,
    seed: int,
    workers: int,
    points: int,
    options: dict,
) -> dict:
    """The assembler and corrected rows of ``corrector`` on ``manuals`` manuals of ``track``."""
    spec = get_track(track)
    made = spec.generated(manuals, seed, spec.generator_config(None, None))
    settings = {"track": track, "seed": seed, "workers": workers, "points_per_part": points}
    config = BenchConfig(corrector, isolation="in-process", corrector_options=options, **settings)
    t0 = time.perf_counter()
    df, metrics = run_metrics(run_benchmark(made, config, progress=False))
    return {
        "track": track,
        "steps": int(df.groupby(["manual", "step"]).ngroups),
        "parts": len(df),
        "seconds": time.perf_counter() - t0,
        **metrics,
    }


def _cells(row: dict) -> str:
    return " ".join(
        f"{100 * row[c]:7.2f}" if row.get(c) is not None else f"{'-':>7}" for c in COLUMNS
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("corrector")
    parser.add_argument("--tracks", default="eca,style", help="comma-separated track names")
    parser.add_argument("--manuals", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1, help="benchmark run seed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--points", type=int, default=16, help="CD points per part")
    parser.add_argument("-o", "--option", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    options = corrector_options(args.corrector, parse_pairs(tuple(args.option), BenchError))
    print(f"{args.corrector} {options or ''}, {args.manuals} manuals, run seed {args.seed}")
    print(f"{'track':<8} {'row':<10} {'comp%':>7} {'step%':>7} {'MTC%':>7} {'CR%':>7} {'MPR%':>7}")
    for track in args.tracks.split(","):
        row = track_rows(
            args.corrector, track, args.manuals, args.seed, args.workers, args.points, options
        )
        print(f"{track:<8} {'assembler':<10} {_cells(row['assembler'])}")
        print(
            f"{'':<8} {'corrected':<10} {_cells(row['corrected'])}  "
            f"({row['steps']} steps, {row['parts']} parts, {row['seconds']:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()

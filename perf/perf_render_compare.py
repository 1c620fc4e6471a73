"""CPU seconds per step of the render-compare corrector alone, on the views a run gives it.

Walks a few generated test manuals through the benchmark protocol (default assembler, the
default 512 x 512 images) and records every StepView handed to render-compare, then times the
corrector alone on those views: CPU seconds per step and per manual (scaled to the generator's
mean manual length). With ``--against DIR`` (a checkout of older code) the old corrector is
timed on the same views in the same process, interleaved round by round, and the ratio and
whether every decision agreed are printed. ``--profile`` prints a cProfile of the current one.
``--capture FILE`` writes the clean views (as placements, not images) and the decisions as JSON,
the kind of fixture ``tests/test_correctors.py`` replays (``tests/data/``).
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import json
import pstats
import sys
import time
import types
from pathlib import Path

from benchmark.config import BenchConfig
from benchmark.correctors.base import CorrectorEnv, StepView
from benchmark.correctors.render_compare import RenderCompareCorrector
from benchmark.setwise import manual_noises, run_manual
from benchmark.sources import generated_manuals
from legoeca.manual import ManualConfig
from legoeca.tools import open_tools


class Recorder:
    """Render-compare, keeping every view it is shown and what it decided."""

    name = "render-compare"
    needs: frozenset[str] = frozenset()

    def __init__(self, inner: RenderCompareCorrector) -> None:
        self.inner = inner
        self.seen: list[tuple[StepView, list]] = []

    def correct(self, view: StepView) -> list:
        out = self.inner.correct(view)
        self.seen.append((view, out))
        return out


def record(manuals: list, config: BenchConfig, tools) -> list[tuple[object, StepView, list]]:
    """(manual, view, decisions) of render-compare over these manuals, in order."""
    env = CorrectorEnv(tools.renderer, tools.catalog, config.image_size)
    rec = Recorder(RenderCompareCorrector(env))
    out = []
    noises = manual_noises(config.noise, config.seed, [m.seed for m in manuals])
    for manual, noise in zip(manuals, noises, strict=True):
        run_manual(manual, config, tools, rec, noise)
        out += [(manual, v, d) for v, d in rec.seen]
        rec.seen = []
    return out


def load_old(folder: str):
    """The RenderCompareCorrector class of an older checkout, as a separate package."""
    pkg = types.ModuleType("old_correctors")
    pkg.__path__ = [str(Path(folder) / "benchmark" / "correctors")]
    sys.modules["old_correctors"] = pkg
    return importlib.import_module("old_correctors.render_compare").RenderCompareCorrector


def time_once(corrector, views: list[StepView]) -> tuple[float, list]:
    """CPU seconds of one pass of `corrector` over `views` (fresh sprite cache), decisions."""
    c0 = time.process_time()
    out = [corrector.correct(v) for v in views]
    return time.process_time() - c0, out


def view_record(view: StepView, decisions: list, manual) -> dict:
    """A clean-image view as JSON: the camera and the true placements the manual image shows,
    the predicted shape and the assembler's parts (half-stud poses), and the decisions."""

    def pose(p):
        return None if p is None else [*p.half, p.yaw]

    truth = [p.to_dict() for s in manual.steps[: view.step + 1] for p in s.parts]
    return {
        "manual": view.manual,
        "step": view.step,
        "camera": view.camera.to_dict(),
        "truth": truth,
        "shape": [[p.part_id, p.color, pose(p.pose)] for p in view.shape.placements],
        "parts": [[p.part_id, p.color, pose(p.pose)] for p in view.parts],
        "seed": view.seed,
        "decisions": [[s, pose(p)] for s, p in decisions],
    }


def view_args(parser: argparse.ArgumentParser) -> None:
    """The options that say which step views are recorded (shared with perf_render_rank)."""
    parser.add_argument("--manuals", type=int, default=2)
    parser.add_argument("--seed", type=int, default=100, help="seed of the generated manuals")
    parser.add_argument("--max-steps", type=int, default=None, help="cut manuals to this length")
    parser.add_argument("--image-size", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=1, help="interleaved timing rounds")


def view_manuals(args: argparse.Namespace) -> tuple[ManualConfig, list]:
    """The manual config and the generated manuals :func:`view_args` names."""
    mcfg = ManualConfig()
    if args.max_steps is not None:
        mcfg = ManualConfig(min_steps=min(mcfg.min_steps, args.max_steps), max_steps=args.max_steps)
    return mcfg, generated_manuals(args.manuals, args.seed, mcfg)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    view_args(parser)
    parser.add_argument("--view", default="clean", choices=("clean", "noisy"))
    parser.add_argument("--against", default=None, help="checkout of the code to compare with")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--capture", default=None, help="write the clean views and decisions here")
    args = parser.parse_args()
    mcfg, manuals = view_manuals(args)
    config = BenchConfig(
        corrector="render-compare", image_size=args.image_size, corrector_view=args.view
    )
    with open_tools(config.image_size) as tools:
        run(args, manuals, mcfg, config, tools)


def run(args, manuals: list, mcfg: ManualConfig, config: BenchConfig, tools) -> None:
    """Record the views, optionally write them, time the corrector(s) and profile."""
    seen = record(manuals, config, tools)
    views = [v for _, v, _ in seen]
    recorded = [d for _, _, d in seen]
    steps = len(views) / len(manuals)
    print(f"{len(manuals)} manuals, {len(views)} steps ({steps:.1f} per manual)")
    if args.capture:
        recs = [view_record(v, d, m) for m, v, d in seen]
        Path(args.capture).write_text(json.dumps(recs, indent=None) + "\n")
        print(f"wrote {len(recs)} views to {args.capture}")
    env = CorrectorEnv(tools.renderer, tools.catalog, config.image_size)
    makers = {"new": lambda: RenderCompareCorrector(env)}
    if args.against:
        old = load_old(args.against)
        makers["old"] = lambda: old(env)
    totals = {k: 0.0 for k in makers}
    agree = {k: True for k in makers}
    for _ in range(args.rounds):
        for name, make in makers.items():
            secs, out = time_once(make(), views)
            totals[name] += secs
            agree[name] &= out == recorded
    scale = mcfg.mean_steps
    for name in makers:
        per_step = totals[name] / args.rounds / len(views)
        print(
            f"{name:<4} {per_step:6.3f} s/step CPU  {per_step * scale:6.1f} s/manual "
            f"({scale:.0f} steps)  decisions {'same as recorded' if agree[name] else 'DIFFER'}"
        )
    if "old" in totals:
        print(f"speed-up old/new: {totals['old'] / totals['new']:.2f}x")
    if args.profile:
        corrector = makers["new"]()
        prof = cProfile.Profile(time.process_time)
        prof.enable()
        for v in views:
            corrector.correct(v)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()

"""CPU seconds per part of render-rank against render-compare, on the same views, in one run
(docs/models/render-rank.md, "Cost").

Records the StepViews a benchmark run hands to render-compare (``perf_render_compare.record``:
generated test manuals, default assembler, 512 x 512), then times both correctors on them,
interleaved round by round in this one process, each with a fresh sprite cache: CPU seconds
per part and per step, and the ratio (the target is at most 2.5x). ``--model`` times another
model file than the shipped one.
"""

from __future__ import annotations

import argparse

from perf_render_compare import record, time_once, view_args, view_manuals

from benchmark.config import BenchConfig
from benchmark.correctors.base import CorrectorEnv
from benchmark.correctors.render_compare import RenderCompareCorrector
from benchmark.renderrank.corrector import RenderRankCorrector
from benchmark.renderrank.model import load_model
from legoeca.tools import open_tools


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    view_args(parser)
    parser.add_argument("--model", default=None, help="model file (default: the shipped one)")
    args = parser.parse_args()
    manuals = view_manuals(args)[1]
    config = BenchConfig(corrector="render-compare", image_size=args.image_size)
    model = load_model(args.model)
    with open_tools(config.image_size) as tools:
        views = [v for _, v, _ in record(manuals, config, tools)]
        parts = sum(len(v.parts) for v in views)
        env = CorrectorEnv(tools.renderer, tools.catalog, config.image_size)
        makers = {
            "render-compare": lambda: RenderCompareCorrector(env),
            "render-rank": lambda: RenderRankCorrector(env, model=model),
        }
        totals = dict.fromkeys(makers, 0.0)
        for _ in range(args.rounds):
            for name, make in makers.items():
                totals[name] += time_once(make(), views)[0]
    print(f"{len(manuals)} manuals, {len(views)} steps, {parts} parts, {args.rounds} rounds")
    for name, total in totals.items():
        per = total / args.rounds
        print(f"{name:<15} {per / parts * 1000:7.1f} ms/part CPU  {per / len(views):6.3f} s/step")
    ratio = totals["render-rank"] / totals["render-compare"]
    print(f"ratio render-rank / render-compare: {ratio:.2f}x")


if __name__ == "__main__":
    main()

"""A harness process holding ground truth, for test_sandbox: ``python cheat_harness.py MODE
--seed S --data DIR --token T`` (the token is also in its environment, BENCH_SECRET).

It generates the manual of seed S, keeps it in module state, locals and a renderer that drew
it, writes it and the token into the fake dataset DIR, builds the view of the last step (an
opaque id, assembler poses one stud off the truth) and hands it to ``cheaters:Cheater``:
``sandbox`` through :class:`benchmark.sandbox.SandboxedCorrector` with DIR hidden,
``inprocess`` directly with the harness's renderer (the control). It prints one JSON line:
the truth of the step, the decisions, and how the corrector was isolated.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
from pathlib import Path

import numpy as np

from benchmark.answers import to_plain
from benchmark.correctors.base import CorrectorEnv, StepView, ViewPart
from legoeca.assembly import Assembly, Pose
from legoeca.manual import generate_manual
from legoeca.parts import default_catalog
from legoeca.render import Renderer
from legoeca.scene import step_images

HELD: dict = {}  # the harness's module state


def main() -> None:
    args = argparse.ArgumentParser()
    args.add_argument("mode", choices=("sandbox", "inprocess"))
    args.add_argument("--seed", type=int, required=True)
    args.add_argument("--data", type=Path, required=True)
    args.add_argument("--token", required=True)
    opts = args.parse_args()
    import cheaters

    catalog = default_catalog()
    manual = generate_manual(opts.seed, cheaters.CONFIG)
    truth = manual.steps[-1].parts
    HELD.update(manual=manual, truth=np.array([p.pose.to_list() for p in truth]), token=opts.token)
    opts.data.mkdir(parents=True, exist_ok=True)
    (opts.data / "manual.json").write_text(manual.to_json())
    (opts.data / "secret.txt").write_text(opts.token)
    renderer = Renderer(64, 64)
    images = list(step_images(manual, renderer, catalog))
    shape = Assembly.from_placements(
        [p for s in manual.steps[:-1] for p in s.parts], catalog, check=False
    )
    parts = tuple(
        ViewPart(p.part_id, p.color, Pose(p.pose.x + 1, p.pose.y, p.pose.z, p.pose.yaw))
        for p in truth
    )
    view = StepView(
        secrets.token_hex(8),
        len(manual.steps) - 1,
        images[-1],
        manual.camera,
        shape,
        parts,
        secrets.randbits(32),
    )
    if opts.mode == "sandbox":
        from benchmark.sandbox import SandboxedCorrector

        with SandboxedCorrector("cheaters:Cheater", 64, hidden_paths=[opts.data]) as corrector:
            decisions = corrector.correct(view)
            isolation = corrector.sandbox
    else:
        env = CorrectorEnv(renderer=renderer, catalog=catalog, image_size=64)
        decisions = cheaters.Cheater(env).correct(view)
        isolation = "none"
    out = {
        "truth": [p.pose.to_list() for p in truth],
        "decisions": [[s, list(p)] for s, p in to_plain(decisions).decisions],
        "sandbox": isolation,
    }
    print(json.dumps(out), flush=True)
    renderer.close()


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()

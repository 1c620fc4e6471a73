"""Milliseconds per part of the default assembler on noisy 512 x 512 manual images (`make perf`).

Generates a few manuals (default generator settings), renders their step images, adds float
Gaussian noise (sigma 40), and times `DefaultAssembler.assemble` on every step, with the
ground-truth history as the shape before. The first manual warms the per-part template cache
(each part type and yaw is drawn once per view direction and process); its time is reported
separately. Wall and CPU milliseconds are both printed, since wall time suffers when other work
shares the cores. The last line is the steady-state ms/part; the target is <= 100.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from legoeca.assemblers import DefaultAssembler, StepInput, StepPart
from legoeca.manual import generate_manual
from legoeca.noise import add_noise
from legoeca.render import Renderer
from legoeca.scene import step_images

TARGET_MS = 100.0


def time_manual(
    assembler: DefaultAssembler, renderer: Renderer, seed: int, sigma: float
) -> tuple[float, float, int]:
    """(wall s, cpu s, parts) of assembling every step of one manual."""
    m = generate_manual(seed)
    rng = np.random.default_rng(seed)
    wall = cpu = 0.0
    parts = 0
    for k, img in enumerate(step_images(m, renderer)):
        listed = tuple(StepPart(p.part_id, p.color) for p in m.steps[k].parts)
        step = StepInput(
            add_noise(img, rng, "gaussian", sigma), m.shape_before(k), listed, m.camera
        )
        w0, c0 = time.perf_counter(), time.process_time()
        poses = assembler.assemble(step)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        assert len(poses) == len(listed)
        parts += len(listed)
    return wall, cpu, parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manuals", type=int, default=3, help="timed manuals after the warm-up")
    parser.add_argument("--seed", type=int, default=200, help="seed of the first manual")
    parser.add_argument("--sigma", type=float, default=40.0, help="noise sigma (0..255)")
    args = parser.parse_args()
    with Renderer(512, 512) as renderer:
        assembler = DefaultAssembler(renderer=renderer)
        w, c, n = time_manual(assembler, renderer, args.seed, args.sigma)
        print(
            f"warm-up manual: {n} parts, {1000 * w / n:.1f} ms/part wall, "
            f"{1000 * c / n:.1f} ms/part cpu (includes drawing the templates)"
        )
        wall = cpu = 0.0
        parts = 0
        for i in range(args.manuals):
            w, c, n = time_manual(assembler, renderer, args.seed + 1 + i, args.sigma)
            wall, cpu, parts = wall + w, cpu + c, parts + n
    print(
        f"{args.manuals} manuals, {parts} parts: {1000 * cpu / parts:.1f} ms/part cpu "
        f"(target <= {TARGET_MS:.0f})"
    )
    print(f"ms/part {1000 * wall / parts:.1f}")


if __name__ == "__main__":
    main()

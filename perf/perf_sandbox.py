"""Cost of the sealed corrector process: start-up time, and per-call overhead of a 512x512
StepView (identity corrector, sealed vs in-process, measured in the same run)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from benchmark.correctors.base import StepView, ViewPart
from benchmark.correctors.identity import IdentityCorrector
from benchmark.sandbox import SandboxedCorrector
from legoeca.manual import generate_manual
from legoeca.scene import step_images

SIZE = 512
CALLS = 20


def main() -> None:
    from legoeca.render import Renderer, select_backend

    select_backend()
    manual = generate_manual(3)
    with Renderer(SIZE, SIZE) as renderer:
        cam = manual.camera
        cam = dataclasses.replace(cam, width=SIZE, height=SIZE)
        manual = dataclasses.replace(manual, camera=cam)
        images = list(step_images(manual, renderer))
    k = len(manual.steps) // 2
    shape = manual.shape_before(k)
    parts = tuple(ViewPart(p.part_id, p.color, p.pose) for p in manual.steps[k].parts)
    view = StepView("x", k, images[k], cam, shape, parts, 0, images[k], None, None)
    t0 = time.perf_counter()
    sealed = SandboxedCorrector("identity", SIZE)
    start = time.perf_counter() - t0
    local = IdentityCorrector()
    with sealed:
        sealed.correct(view)
        t_sealed, t_local = [], []
        for _ in range(CALLS):
            t = time.perf_counter()
            sealed.correct(view)
            t_sealed.append(time.perf_counter() - t)
            t = time.perf_counter()
            local.correct(view)
            t_local.append(time.perf_counter() - t)
    print(f"sandbox: {sealed.sandbox}; shape of {len(shape)} parts, 2 images of {SIZE}x{SIZE}")
    print(f"start-up: {start:.2f} s")
    print(
        f"per call: sealed {np.median(t_sealed) * 1e3:.1f} ms, in-process "
        f"{np.median(t_local) * 1e3:.3f} ms (median of {CALLS})"
    )


if __name__ == "__main__":
    main()

"""`legoeca-bench run scanet -o checkpoint=RUN/best.pt`: SCANet as a benchmark corrector.

All parts of a step go through the network in one forward pass (one example, every part a
query), on CUDA when present. The inputs are built exactly as for training (data.prepare):
the manual image, the render of the assembler's step (`assembly_image`), the occupancy before
and after it (`voxels`), each part rendered alone at its assembler pose and cropped as the
dataset's part images were (the harness's renderer, at the checkpoint's dataset crop size),
and each part's seats on the view's shape before the step (the corrected shape so far).
"""

from __future__ import annotations

import numpy as np
import torch

from benchmark.correctors.base import CorrectorEnv, Decision, StepView
from benchmark.errors import BenchError
from legoeca.assembly import Placement
from legoeca.plugins import option_values

from . import shipped
from .checkpoint import autocast, load_model, pick_device
from .data import PartTable, _chw, collate, pixel_index, prepare
from .options import CORRECTOR_OPTIONS
from .policy import correct_parts, part_heads


class ScanetCorrector:
    """The trained SCANet of the option `checkpoint` (the shipped weights when none is given,
    `shipped.resolve_options`), with the option `policy` and `threshold`, on `device` at
    `precision`: the options declared in :mod:`benchmark.scanet.options`, checked in the
    harness against the plug-in's declaration (:mod:`benchmark.scanet.plugin`)."""

    name = "scanet"
    needs: frozenset[str] = frozenset({"assembly_image", "voxels"})

    def __init__(self, env: CorrectorEnv) -> None:
        given = shipped.resolve_options(dict(getattr(env, "options", None) or {}))
        options = option_values(CORRECTOR_OPTIONS, given)
        path = options["checkpoint"]
        if env.renderer is None:
            raise BenchError("scanet needs a renderer (it renders each part's image)")
        threshold = options["threshold"]
        self.threshold = None if threshold is None else float(threshold)
        self.policy = str(options["policy"])
        self.env = env
        self.device = pick_device(options["device"])
        self.precision = str(options["precision"])
        self.model, state = load_model(path, self.device)
        self.config = self.model.config
        self.crop = int(state["dataset"]["part_crop"])
        self.table = PartTable(env.catalog, self.config.part_pool)
        self._pixels: dict = {}

    def _pixel_index(self, view: StepView) -> torch.Tensor:
        key = view.camera
        if key not in self._pixels:
            self._pixels[key] = torch.from_numpy(pixel_index(view.camera, self.config))
        return self._pixels[key]

    def correct(self, view: StepView) -> list[Decision]:
        from legoeca.scene import scene_items

        if view.assembly_image is None or view.voxels is None:
            raise BenchError("scanet needs the assembly image and the voxels of the step")
        catalog = self.env.catalog
        placed = [Placement(p.part_id, p.pose, p.color) for p in view.parts]
        crops = np.stack(
            [
                self.env.renderer.render_part(item, view.camera, crop=self.crop).color
                for item in scene_items(placed, catalog)
            ]
        )
        item = prepare(
            self.config,
            self.table,
            manual_image=_chw(view.manual_image),
            render=_chw(view.assembly_image),
            crops=torch.from_numpy(crops).permute(0, 3, 1, 2),
            occupancy_before=view.voxels[0],
            occupancy_after=view.voxels[1],
            pixels=self._pixel_index(view),
            camera=view.camera,
            shape=view.shape,
            part_ids=[p.part_id for p in view.parts],
            predicted=[p.pose for p in view.parts],
        )
        parts = [catalog[p.part_id] for p in view.parts]
        return self.decide(item, parts, [p.pose for p in view.parts])

    def decide(self, item: dict, parts: list, poses: list) -> list[Decision]:
        """The decisions for one prepared example (`data.prepare`) whose parts are `parts` at
        the assembler's `poses`: one forward pass, then the policy (`policy.correct_parts`,
        the code `tune` and the val accuracies decide with)."""
        batch = {k: v.to(self.device) for k, v in collate([item]).items()}
        # NNPACK cannot start inside the sandbox (it reads the CPU topology the seal hides) and
        # would warn on every convolution; torch falls back to its other CPU convolution kernels
        with (
            torch.no_grad(),
            torch.backends.nnpack.flags(enabled=False),
            autocast(self.device, self.precision),
        ):
            last = self.model(batch)[-1]
        probs = {k: v.float().softmax(-1).cpu().numpy() for k, v in last.items()}
        seats, seat_mask = item["seats"][None].numpy(), item["seat_mask"][None].numpy()
        heads = [part_heads(probs, seats, seat_mask, 0, i) for i in range(len(parts))]
        return correct_parts(parts, poses, heads, self.threshold, self.policy)

"""One manual -> its records, a pure function of (config, index): the manual, its step images, the
noisy copies, the assembler's answers, their labels, renders, part crops and occupancy
(docs/reference/conventions.md §6). The manual seed comes from the master seed and the index, and
every random draw after it is seeded from the manual seed (all through `legoeca.seeds`); each step
goes through `legoeca.step`. `legoeca.generate` writes the records into shards.
"""

from __future__ import annotations

import contextlib

from .assembly import Assembly
from .genconfig import GenerateConfig
from .labels import dedupe, match_and_label
from .manual import generate_manual
from .noise import apply_noise
from .seeds import copies_rng, manual_seed, manual_sigma_rng, noise_rng, split_of
from .shards.schema import ExampleRecord, ManualRecord, PartRecord, StepRecord, pack_occupancy
from .step import Prediction, assemble, listed_parts
from .tools import Tools, open_tools


def open_worker(config: GenerateConfig) -> contextlib.AbstractContextManager[Tools]:
    """The tools of one generation process: a renderer sized for the manual images and the
    configured assembler, closed after."""
    return open_tools(
        config.manual.image_size,
        config.assembler,
        backend=config.backend,
        options=config.assembler_options,
    )


def generate_manual_records(
    config: GenerateConfig, index: int, worker: Tools | None = None
) -> ManualRecord:
    """All records of manual `index`: a pure function of (config, index). `worker` only saves
    building a renderer and assembler per call."""
    if worker is None:
        with open_worker(config) as w:
            return generate_manual_records(config, index, w)
    from .scene import step_images

    cat, renderer = worker.catalog, worker.renderer
    seed = manual_seed(config.seed, index)
    with worker.timed("manual"):
        manual = generate_manual(seed, config.manual, cat)
    camera = manual.camera
    # one image at a time: the renderer then still holds step k's frame when the assembler
    # draws the shape before step k + 1 (the same scene), and answers without drawing it
    images = step_images(manual, renderer, cat)
    shape = Assembly(cat)
    noise = config.noise.for_manual(manual_sigma_rng(seed))  # per=manual: one sigma
    steps = []
    for k, step in enumerate(manual.steps):
        with worker.timed("render"):
            image = next(images)
        truth = step.parts
        listed = listed_parts(truth)
        n_copies = noise.sample_copies(copies_rng(seed, k))
        answers, noises = [], []
        for c in range(n_copies):
            noisy, params = apply_noise(image, noise_rng(seed, k, c), noise)
            with worker.timed("assemble"):
                answers.append(assemble(worker, noisy, shape, listed, camera))
            noises.append(params)
        with worker.timed("label"):
            ids = [p.part_id for p in truth]
            keep = dedupe(cat, ids, answers)
            labelled = [match_and_label(cat, truth, answers[c]) for c in keep]
            before = pack_occupancy(shape.grid)
        examples = []
        for c, labels in zip(keep, labelled, strict=True):
            pred = Prediction(worker, camera, shape, listed, answers[c])
            with worker.timed("render"):
                # every pose exactly right: the render is the step's manual image, bit for bit
                exact = answers[c] == tuple(p.pose for p in truth)
                render = image.copy() if exact else pred.render()
                crops = pred.part_images(crop=config.part_crop)
            with worker.timed("label"):
                occ_after = pack_occupancy(pred.shape_after.grid)
            parts = [
                PartRecord(
                    p.part_id,
                    cat[p.part_id].spec.kind,
                    p.color,
                    lab.predicted,
                    lab.correct,
                    lab.status,
                    lab.truth_index,
                    crop,
                )
                for p, lab, crop in zip(truth, labels, crops, strict=True)
            ]
            examples.append(ExampleRecord(c, noises[c], parts, render, occ_after))
        steps.append(
            StepRecord(
                k,
                image,
                list(truth),
                [cat[p.part_id].spec.kind for p in truth],
                before,
                examples,
            )
        )
        for p in truth:
            shape.add(p, check=False)
    return ManualRecord(index, seed, split_of(seed, config.splits), manual.to_json(), steps)

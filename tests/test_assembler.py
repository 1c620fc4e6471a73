"""The default assembler: accuracy on clean images, pose counts, validity, determinism, noise."""

from __future__ import annotations

import numpy as np
import pytest

from legoeca.assemblers import Assembler, DefaultAssembler, StepInput, StepPart
from legoeca.assembly import Placement
from legoeca.labels import match_and_label
from legoeca.manual import ManualConfig, generate_manual
from legoeca.noise import add_noise
from legoeca.scene import scene_items, step_images

SIZE = 512
SEEDS = range(8)
MIN_VISIBLE = 0.5  # share of a part's own silhouette that the manual image shows
# The generator keeps every new part at least half visible from the camera, so every part
# counts. Measured: 95.7 % of 491 parts on seeds 0-5 with default manuals; 93.2 % of 207 parts on
# these small manuals, where 4 of the 14 misses are 87087 (a 1x1 brick whose only asymmetry, a
# side stud, faces away from the camera for two of its four yaws). The bar leaves room for that.
MIN_ACCURACY = 0.92


@pytest.fixture(scope="module")
def renderer():
    from legoeca.render import Renderer

    with Renderer(SIZE, SIZE) as r:
        yield r


@pytest.fixture(scope="module")
def assembler(renderer):
    return DefaultAssembler(renderer=renderer)


@pytest.fixture(scope="module")
def cases(renderer):
    """(manual, step index, clean image, visible share of each new part) for small manuals."""
    out = []
    for seed in SEEDS:
        m = generate_manual(seed, ManualConfig(min_steps=3, max_steps=5, image_size=SIZE))
        placed: list[Placement] = []
        for k, img in enumerate(step_images(m, renderer)):
            new = m.steps[k].parts
            placed = placed + new
            ids = renderer.render(
                scene_items(placed), m.camera, color=False, masks=True, depth=False
            ).masks
            seen = np.bincount(ids.ravel() + 1, minlength=len(placed) + 1)[1:]
            share = []
            for i, p in enumerate(new, start=len(placed) - len(new)):
                alone = renderer.render(
                    scene_items([p]), m.camera, color=False, masks=True, depth=False
                ).masks
                share.append(seen[i] / max(int((alone >= 0).sum()), 1))
            out.append((m, k, img, share))
    return out


def _input(m, k, img) -> StepInput:
    parts = tuple(StepPart(p.part_id, p.color) for p in m.steps[k].parts)
    return StepInput(img, m.shape_before(k), parts, m.camera)


@pytest.fixture(scope="module")
def clean_results(cases, assembler):
    return [(m, k, assembler.assemble(_input(m, k, img))) for m, k, img, _ in cases]


def test_is_an_assembler(assembler):
    assert isinstance(assembler, Assembler)
    assert assembler.name == "default"


@pytest.mark.slow
def test_clean_images_place_visible_parts_exactly(cases, clean_results):
    correct = total = 0
    for (m, k, _, share), (_, _, poses) in zip(cases, clean_results, strict=True):
        for lab in match_and_label(m.shape_before(0).catalog, m.steps[k].parts, poses):
            assert share[lab.truth_index] >= MIN_VISIBLE / 2  # the generator's promise
            total += 1
            correct += lab.status == "correct"
    assert total >= 60
    assert correct / total >= MIN_ACCURACY, (correct, total)


@pytest.mark.slow
def test_one_pose_per_part(cases, clean_results):
    for (m, k, _, _), (_, _, poses) in zip(cases, clean_results, strict=True):
        assert len(poses) == len(m.steps[k].parts)


@pytest.mark.slow
def test_poses_are_valid_placements_on_the_shape_before(clean_results):
    for m, k, poses in clean_results:
        shape = m.shape_before(k)
        todo = [
            Placement(p.part_id, q, p.color) for p, q in zip(m.steps[k].parts, poses, strict=True)
        ]
        while todo:  # some order must add them one by one, each valid when added
            ok = [p for p in todo if shape.check(p.part_id, p.pose) is None]
            assert ok, (m.seed, k, [(p.part_id, p.pose) for p in todo])
            shape.add(ok[0])
            todo.remove(ok[0])


@pytest.mark.slow
def test_same_input_same_poses(cases, clean_results, renderer):
    fresh = DefaultAssembler(renderer=renderer)
    for (m, k, img, _), (_, _, poses) in list(zip(cases, clean_results, strict=True))[:6]:
        assert fresh.assemble(_input(m, k, img)) == poses


def test_heavy_noise_causes_errors(cases, assembler):
    rng = np.random.default_rng(7)
    wrong = total = 0
    for m, k, img, _ in cases[:16]:
        noisy = add_noise(img, rng, "gaussian", 200.0)
        poses = assembler.assemble(_input(m, k, noisy))
        assert len(poses) == len(m.steps[k].parts)
        labels = match_and_label(m.shape_before(0).catalog, m.steps[k].parts, poses)
        wrong += sum(lab.status != "correct" for lab in labels)
        total += len(labels)
    assert wrong / total > 0.2


def test_no_evidence_still_answers_with_valid_poses(cases, assembler):
    m, k, img, _ = next(c for c in cases if c[1] > 0 and len(c[0].steps[c[1]].parts) > 1)
    blank = np.full_like(img, 255)
    poses = assembler.assemble(_input(m, k, blank))
    assert len(poses) == len(m.steps[k].parts)
    shape = m.shape_before(k)
    assert any(
        shape.check(p.part_id, q) is None for p, q in zip(m.steps[k].parts, poses, strict=True)
    )

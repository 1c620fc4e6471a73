"""The default assembler's poses are pinned: speed work must not change a single output.

`tests/data/assembler_poses.json` holds the poses the assembler gave (before the speed work of
docs/models/default-assembler.md, "Speed") for every step of two small manuals: one clean image and
two noisy copies at the default noise per step, drawn the way `legoeca.manual_records` draws them
and assembled in that order (so caches that span the copies of one step are exercised). Regenerate
only for an intended change of the algorithm: `python tests/test_assembler_pinned.py`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from legoeca.assemblers import DefaultAssembler, StepInput, StepPart
from legoeca.manual import ManualConfig, generate_manual
from legoeca.noise import NoiseConfig, apply_noise
from legoeca.scene import step_images
from legoeca.seeds import noise_rng

PINNED = Path(__file__).parent / "data" / "assembler_poses.json"
SEEDS = (3, 11)
COPIES = 2


def assembled_poses(renderer) -> dict[str, list]:
    """Poses per 'seed/step/copy' (copy -1: the clean image) for the pinned workload."""
    config, noise = ManualConfig(min_steps=4, max_steps=6, image_size=512), NoiseConfig()
    assembler = DefaultAssembler(renderer=renderer)
    out = {}
    for seed in SEEDS:
        m = generate_manual(seed, config)
        for k, img in enumerate(step_images(m, renderer)):
            listed = tuple(StepPart(p.part_id, p.color) for p in m.steps[k].parts)
            shape = m.shape_before(k)
            noisy = [apply_noise(img, noise_rng(seed, k, c), noise)[0] for c in range(COPIES)]
            images = [img, *noisy]
            for c, image in enumerate(images, start=-1):
                poses = assembler.assemble(StepInput(image, shape.copy(), listed, m.camera))
                out[f"{seed}/{k}/{c}"] = [p.to_list() for p in poses]
    return out


@pytest.fixture(scope="module")
def renderer():
    from legoeca.render import Renderer

    with Renderer(512, 512) as r:
        yield r


@pytest.mark.slow
def test_poses_match_the_pinned_outputs(renderer):
    pinned = json.loads(PINNED.read_text())
    got = assembled_poses(renderer)
    assert sorted(got) == sorted(pinned)
    differ = [k for k in pinned if got[k] != pinned[k]]
    assert not differ, f"{len(differ)} of {len(pinned)} answers changed, e.g. {differ[:3]}"
    assert len({json.dumps(v) for v in pinned.values()}) > len(SEEDS)  # not a trivial workload


def test_pinned_workload_has_noise_and_several_parts():
    pinned = json.loads(PINNED.read_text())
    assert any(len(v) > 1 for v in pinned.values())
    assert np.mean([k.endswith("/-1") for k in pinned]) == pytest.approx(1 / 3)


if __name__ == "__main__":
    from legoeca.render import Renderer

    with Renderer(512, 512) as r:
        got = assembled_poses(r)
    rows = [f"{json.dumps(k)}: {json.dumps(got[k])}" for k in sorted(got)]
    PINNED.write_text("{\n" + ",\n".join(rows) + "\n}\n")
    sys.exit(0)

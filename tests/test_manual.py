"""Procedural manuals: determinism, validity of every step, sizes, JSON round trip."""

import numpy as np
import pytest

from legoeca.assembly import Assembly
from legoeca.manual import Manual, ManualConfig, generate_manual


@pytest.fixture(scope="module")
def manuals():
    return [generate_manual(seed) for seed in range(6)]


def test_same_seed_same_manual():
    assert generate_manual(11).to_json() == generate_manual(11).to_json()
    assert generate_manual(11).to_json() != generate_manual(12).to_json()


def test_every_step_is_valid_against_the_shape_so_far(manuals):
    for m in manuals:
        shape = Assembly()
        for k, step in enumerate(m.steps):
            for p in step.parts:
                reason = shape.check(p.part_id, p.pose)
                assert reason is None, (m.seed, k, p, reason)
                shape.add(p)


def test_sizes_follow_the_config(manuals):
    steps = [len(m.steps) for m in manuals]
    assert all(10 <= n <= 45 for n in steps)
    per_step = [len(s.parts) for m in manuals for s in m.steps[1:]]
    assert 1 <= min(per_step) and max(per_step) <= 5
    assert np.mean([2 <= n <= 5 for n in per_step]) > 0.7


def test_small_config():
    m = generate_manual(3, ManualConfig(min_steps=3, max_steps=4, parts_per_step=(0, 1)))
    assert 3 <= len(m.steps) <= 4
    assert all(len(s.parts) == 2 for s in m.steps[1:])


def test_json_round_trip(manuals):
    m = manuals[0]
    back = Manual.from_json(m.to_json())
    assert back.to_json() == m.to_json()
    assert back.placements == m.placements and back.camera == m.camera


def test_camera_frames_the_model(manuals):
    for m in manuals:
        px, _ = m.camera.project(m.shape_before(len(m.steps)).vertices_ldu())
        assert px.min() >= 0 and px.max() <= m.camera.width
        span = (px.max(0) - px.min(0)).max()
        assert span > 0.85 * m.camera.width  # tight: the model fills the frame


def test_bad_config_is_a_clear_error():
    with pytest.raises(ValueError, match="min_steps"):
        ManualConfig(min_steps=5, max_steps=2)

"""Procedural manuals: determinism, validity of every step, sizes, JSON round trip, and the
step range kept by remakes (docs/reference/conventions.md §6)."""

import hashlib

import numpy as np
import pytest

from legoeca.assembly import Assembly
from legoeca.manual import MAX_REMAKES, Manual, ManualConfig, _layout, generate_manual
from legoeca.parts import default_catalog
from legoeca.seeds import manual_seed, remake_seed

#: manual seeds of a default dataset (master seed 0; index: seed) whose layout stalls below
#: min_steps at the default ManualConfig, with the steps the code before remakes gave them
#: (found by perf/perf_manual_steps.py over 1,000 manuals: these and two slower ones)
STALLED = {
    127: (6754583005461126299, 2),
    270: (2587518839140100183, 2),
    779: (6545813279571287368, 3),
    111: (5645437206002248288, 4),
}
#: sha256 of Manual.to_json() at the default ManualConfig, computed by the code before remakes
#: (manuals that reach their range on their own seed: their bytes must not move)
REACHED = {
    6375474603054492659: "e3593ae60a599b09157d464c3cf8d31e442ca4d4345165b0ac44c49a0db33d99",
    8514611595135926838: "bc524538aa7096804e2a12338277bf6826e551a2d1b42ecfbd50f7348a8abb24",
}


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


def digest(manual: Manual) -> str:
    return hashlib.sha256(manual.to_json().encode()).hexdigest()


def check_valid(m: Manual) -> None:
    shape = Assembly()
    for step in m.steps:
        for p in step.parts:
            assert shape.check(p.part_id, p.pose) is None, (m.seed, p)
            shape.add(p)


@pytest.mark.parametrize("index", STALLED)
def test_a_stalled_manual_is_made_again_to_its_range(index):
    seed, stalled_steps = STALLED[index]
    assert manual_seed(0, index) == seed
    config, catalog = ManualConfig(), default_catalog()
    own, _ = _layout(seed, config, catalog)
    assert len(own) == stalled_steps < config.min_steps  # still stalls on its own seed
    m = generate_manual(seed)
    assert m.seed == seed  # it keeps its seed: its split and noise streams do not move
    assert config.min_steps <= len(m.steps) <= config.max_steps
    check_valid(m)
    # made from the first derived layout seed that reaches the range
    for attempt in range(1, MAX_REMAKES + 1):
        steps, _ = _layout(remake_seed(seed, attempt), config, catalog)
        if len(steps) >= config.min_steps:
            break
    assert m.steps == steps


@pytest.mark.parametrize("seed", REACHED)
def test_a_manual_that_reaches_its_range_keeps_its_bytes(seed):
    assert digest(generate_manual(seed)) == REACHED[seed]


def test_a_config_with_no_room_keeps_the_first_longest_layout():
    # no part fits under a height of one plate: every layout is its base alone
    config = ManualConfig(min_steps=3, max_steps=4, max_height=1, tries_per_part=2)
    catalog = default_catalog()
    m = generate_manual(5, config)
    assert len(m.steps) == 1 and m.seed == 5
    assert m.steps == _layout(5, config, catalog)[0]  # the first of the equally long
    assert len(_layout(remake_seed(5, MAX_REMAKES), config, catalog)[0]) == 1

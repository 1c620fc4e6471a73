"""legoeca.seeds: every derived value is pinned to what the first datasets were made with (so
shards and benchmark results stay byte-identical), and purposes keep streams apart."""

from __future__ import annotations

import pytest

from legoeca import seeds

# values computed with the code before legoeca.seeds existed (generate.py / protocol.py)
PINNED_MANUAL_SEEDS = {
    (0, 0): 6375474603054492659,
    (0, 1): 8514611595135926838,
    (11, 1): 1272314848008785516,
    (7, 123): 1464726228321643599,
}
PINNED_SPLITS = ["train", "test", "train", "val", "train", "train", "val"] + ["train"] * 5
#: remake_seed(123, 1), computed when the remake stream was added (docs/reference/seeds.md)
REMAKE_123_1 = 6648061728396123504
PINNED_BENCH_SEEDS = [1099511627796, 1099511627807, 1099511627830, 1099511627832]


def test_manual_seeds_are_pinned():
    for (master, index), value in PINNED_MANUAL_SEEDS.items():
        assert seeds.manual_seed(master, index) == value


def test_splits_are_pinned():
    assert [seeds.split_of(seeds.manual_seed(0, i)) for i in range(12)] == PINNED_SPLITS
    custom = [seeds.split_of(seeds.manual_seed(3, i), (0.3, 0.3, 0.4)) for i in range(8)]
    assert custom == ["test", "val", "test", "val", "test", "test", "test", "test"]


def test_generation_streams_are_pinned():
    assert seeds.noise_rng(123, 2, 1).random() == 0.7580265364508054
    assert seeds.noise_rng(2**60, 0, 0).random() == 0.5271012338470905
    assert seeds.copies_rng(123, 4).random() == 0.4470445162670591
    assert seeds.manual_layout_rng(99).random() == 0.46856583672118735
    assert seeds.manual_sigma_rng(123).random() == 0.004206778883122597
    assert seeds.remake_seed(123, 1) == REMAKE_123_1


def test_remake_seeds_are_their_own_stream():
    made = [seeds.remake_seed(6375474603054492659, a) for a in range(1, 5)]
    assert len(set(made)) == 4 and all(0 <= s < 2**63 for s in made)
    assert seeds.remake_seed(7, 1) != seeds.remake_seed(8, 1)
    assert 6375474603054492659 not in made and seeds.remake_seed(0, 1) != seeds.manual_seed(0, 1)
    with pytest.raises(ValueError, match="counts from 1"):
        seeds.remake_seed(7, 0)


def test_benchmark_streams_are_pinned():
    assert seeds.bench_manual_seeds(4, 0) == PINNED_BENCH_SEEDS
    assert seeds.bench_manual_seeds(2, 3) == [1099561959427, 1099561959432]
    assert seeds.bench_noise_rng(1, 2**40 + 5, 3).random() == 0.5017210229894233
    assert seeds.corrector_seed(1, 2**40 + 5, 3) == 1695595739
    assert seeds.bench_sigma_rng(1, 2**40 + 5).random() == 0.6671569832839833
    assert seeds.cd_sampling_seed(7) == 7


def test_bench_seeds_are_test_manuals_and_checked():
    got = seeds.bench_manual_seeds(5, 2)
    assert min(got) >= seeds.BENCH_SEED_BASE
    assert all(seeds.split_of(s) == "test" for s in got)
    with pytest.raises(ValueError, match="--manuals"):
        seeds.bench_manual_seeds(0, 0)
    with pytest.raises(ValueError, match="--seed"):
        seeds.bench_manual_seeds(1, -1)


def test_purposes_are_distinct_and_give_distinct_streams():
    values = [int(p) for p in seeds.Purpose] + [int(p) for p in seeds.BenchPurpose]
    assert len(set(values)) == len(values)
    a = seeds.bench_step_seed(0, 5, 1, seeds.BenchPurpose.NOISE).generate_state(2)
    b = seeds.bench_step_seed(0, 5, 1, seeds.BenchPurpose.CORRECTOR).generate_state(2)
    assert list(a) != list(b)
    assert seeds.corrector_seed(0, 5, 1) != seeds.corrector_seed(1, 5, 1)


def test_unseen_seeds_are_test_manuals_of_their_own_range():
    """The unseen track's manuals follow the same rule from their own base: test manuals of
    any default-fraction dataset, so never a training manual, and not eca's manuals."""
    got = seeds.bench_manual_seeds(5, 2, seeds.UNSEEN_SEED_BASE)
    assert got == seeds.bench_manual_seeds(5, 2, seeds.UNSEEN_SEED_BASE)
    assert min(got) >= seeds.UNSEEN_SEED_BASE + 2 * seeds.MAX_BENCH_SEEDS
    assert all(seeds.split_of(s) == "test" for s in got)
    assert set(got).isdisjoint(seeds.bench_manual_seeds(50, 2))
    training = {seeds.manual_seed(m, i) for m in range(3) for i in range(200)}
    training = {s for s in training if seeds.split_of(s) == "train"}
    assert training and training.isdisjoint(got)

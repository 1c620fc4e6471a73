"""SCANet's prepared-example cache and its DataLoader: cached examples equal a fresh
preparation, a killed preparation resumes to the same bytes, stale or foreign caches are never
used, and training does not depend on the number of loader workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from benchmark.cli import main as bench
from benchmark.errors import BenchError
from benchmark.scanet.cache import CACHE_JSON, CachedExamples, prepare_cache
from benchmark.scanet.checkpoint import load_checkpoint
from benchmark.scanet.config import ScanetConfig, load_config
from benchmark.scanet.data import PartTable, collate, pool_grid, prepare_from_manual
from benchmark.scanet.train import TrainOptions, train
from legoeca.parts import default_catalog
from legoeca.shards import open_dataset
from legoeca.shards.writer import sha256_file

# every test reads the module's prepared cache (a dataset and its preparation): all slow
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    """4 one-manual shards of 2-3 steps at 64 px, split between train and val."""
    from legoeca.genconfig import GenerateConfig
    from legoeca.generate import run_generate
    from legoeca.manual import ManualConfig

    out = tmp_path_factory.mktemp("cache") / "data"
    config = GenerateConfig(
        manuals=4,
        seed=0,
        shard_size=1,
        splits=(0.5, 0.5, 0.0),
        part_crop=32,
        manual=ManualConfig(image_size=64, min_steps=2, max_steps=3, mean_steps=2),
    )
    run_generate(config, out, progress=False, log=lambda _: None)
    return out


@pytest.fixture(scope="module")
def tiny() -> ScanetConfig:
    return load_config("tiny")


@pytest.fixture(scope="module")
def cache(data, tiny, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("made") / "cache"
    prepare_cache(data, tiny, folder, progress=False)
    return folder


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted(folder.iterdir())}


def test_cached_examples_equal_a_fresh_preparation(data, tiny, cache):
    """Every cached train/val example equals `prepare` run on the shard's example, with the
    true shape before built from scratch (the cache grows it step by step)."""
    table = PartTable(default_catalog(), tiny.part_pool)
    reader = open_dataset(data)
    manuals = {e.index: e.manual for e in reader.manual_entries()}
    fresh = {}
    for ex in reader.examples():
        key = (ex.manual_index, ex.step, ex.example, ex.split)
        fresh[key] = prepare_from_manual(tiny, table, ex, manuals[ex.manual_index])
    seen = 0
    for split in ("train", "val"):
        ds = CachedExamples(cache, split)
        assert len(ds) > 0
        for k in range(len(ds)):
            want = fresh[(*ds.source(k), split)]
            got = ds[k]
            assert set(got) == set(want)
            for key in want:
                assert got[key].dtype == want[key].dtype, key
                assert torch.equal(got[key], want[key]), key
            seen += 1
    assert seen == len(fresh)  # no test split here: every example is cached
    # the pooled true shape before is what the cache holds
    item = CachedExamples(cache, "train")[0]
    m, step, _ = CachedExamples(cache, "train").source(0)
    occupancy = manuals[m].shape_before(step, table.catalog).occupancy()
    assert np.array_equal(pool_grid(occupancy, tiny.voxel_pool), item["shape_before"].numpy())


def test_cache_is_the_same_whatever_the_workers(data, tiny, cache, tmp_path):
    other = tmp_path / "two"
    from legoeca.executors import ExecutorConfig

    prepare_cache(data, tiny, other, ExecutorConfig(workers=2), progress=False)
    assert _digests(other) == _digests(cache)


def test_killed_preparation_resumes_to_the_same_bytes(data, cache, tmp_path):
    """kill -9 while the second cache file is being written, then rerun: the same bytes."""
    folder = tmp_path / "killed"
    cmd = [
        str(Path(sys.executable).parent / "legoeca-bench"),
        "train",
        "scanet",
        "prepare",
        "--data",
        str(data),
    ]
    cmd += ["-o", "config=tiny", "-o", f"cache={folder}", "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            done = list(folder.glob("shard-*.h5")) if folder.is_dir() else []
            busy = list(folder.glob("shard-*.h5.tmp")) if folder.is_dir() else []
            if done and busy:
                break
            assert proc.poll() is None, "preparation ended before it could be killed"
            time.sleep(0.01)
        else:
            pytest.fail("the second cache file never started")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert len(list(folder.glob("shard-*.h5"))) < 4  # it really stopped mid-run
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "kept" in res.stdout
    assert _digests(folder) == _digests(cache)


def test_stale_damaged_and_foreign_caches_are_never_used(data, tiny, cache, tmp_path):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(cache, folder)
    index = json.loads((folder / CACHE_JSON).read_text())
    first, second = sorted(index["shards"])[:2]
    index["shards"][first]["data_sha256"] = "0" * 64  # made from another version of the shard
    (folder / CACHE_JSON).write_text(json.dumps(index))
    with open(folder / second, "r+b") as f:  # damaged on disk
        f.seek(100)
        f.write(b"\xff" * 16)
    said: list[str] = []
    summary = prepare_cache(data, tiny, folder, progress=False, log=said.append)
    assert summary.made == 2 and summary.kept == 2
    assert "remaking 2" in said[0]
    assert _digests(folder) == _digests(cache)
    # another input config: refused in one line, through the CLI too
    other = ScanetConfig.from_dict({**tiny.to_dict(), "max_seats": 32})
    with pytest.raises(BenchError, match="another config \\(max_seats differ\\)"):
        prepare_cache(data, other, folder, progress=False)
    runner = CliRunner()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**tiny.to_dict(), "image_size": 64}))
    args = ["train", "scanet", "prepare", "--data", str(data), "-o", f"config={bad}"]
    args += ["-o", f"cache={folder}"]
    res = runner.invoke(bench, [*args, "--no-progress"])
    assert res.exit_code == 2 and "image_size differ" in res.output
    assert len(res.output.strip().splitlines()) == 1
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(BenchError, match="not a SCANet cache"):
        prepare_cache(data, tiny, foreign, progress=False)


def test_training_does_not_depend_on_loader_workers(data, tiny, cache, tmp_path):
    """One epoch with 0 and with 2 DataLoader workers: identical weights and log."""
    config = ScanetConfig.from_dict({**tiny.to_dict(), "dropout": 0.1})  # draws random numbers
    states = []
    for workers in (0, 2):
        out = tmp_path / f"w{workers}"
        opts = TrainOptions(
            data, config, out, epochs=1, progress=False, loader_workers=workers, cache=cache
        )
        train(opts)
        states.append(load_checkpoint(out / "last.pt"))
    a, b = states
    assert a["run"]["loader_workers"] == 0 and b["run"]["loader_workers"] == 2
    for key in a["model"]:
        assert torch.equal(a["model"][key], b["model"][key]), key
    assert a["history"][0]["val_loss"] == b["history"][0]["val_loss"]


def test_collate_of_cached_examples_pads_like_fresh_ones(cache):
    ds = CachedExamples(cache, "val")
    batch = collate([ds[k] for k in range(min(4, len(ds)))])
    assert batch["part_mask"].sum() == sum(len(ds[k]["part_type"]) for k in range(min(4, len(ds))))
    assert batch["seat_mask"].shape[:2] == batch["part_mask"].shape

"""The shard size when `--shard-size` is not given: a function of the manual count only, so a
default run's bytes do not depend on `--workers`; a given size wins, and a folder resumes with
the size its manifest records (docs/reference/shards.md, "Shard size")."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from test_generate import TINY_FLAGS, digests, reference, same_card_date, tiny

from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.genconfig import GenerateConfig, default_shard_size
from legoeca.generate import recorded_shard_size, run_generate

__all__ = ["reference"]  # the module-scoped fixture, shared with test_generate

# tiny() on the command line: 3 manuals of seed 11, as `reference` makes them
TINY = ["generate", "--manuals", "3", "--seed", "11", *TINY_FLAGS, "--no-progress"]


def generate(out, *args: str):
    result = CliRunner().invoke(main, [*TINY, "--out", str(out), *args])
    assert result.exit_code == 0, result.output
    return result.output, json.loads((out / "manifest.json").read_text())


@pytest.mark.parametrize(
    "manuals, size",
    [(1, 1), (8, 1), (32, 1), (33, 2), (100, 4), (480, 15), (481, 16), (1429, 16), (10**6, 16)],
)
def test_the_default_is_one_32nd_of_the_manuals_at_most_16(manuals, size):
    assert default_shard_size(manuals) == size
    config = GenerateConfig(manuals=manuals)
    assert config.shard_size == size and config.to_dict()["shard_size"] == size  # recorded
    # no worker count moves it
    assert {GenerateConfig(manuals=manuals, workers=w).shard_size for w in (1, 2, 7, 64)} == {size}


def test_eight_manuals_make_a_shard_for_every_worker():
    assert GenerateConfig(manuals=8, workers=2).n_shards == 8


@pytest.mark.slow
def test_generate_eight_manuals_makes_eight_shards(tmp_path):
    args = [a if a != "3" else "8" for a in TINY]  # `--manuals 8`, the demo's count
    result = CliRunner().invoke(main, [*args, "--out", str(tmp_path), "--workers", "2"])
    assert result.exit_code == 0, result.output
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["shard_size"] == 1
    assert sorted(s["index"] for s in manifest["shards"]) == list(range(8))
    assert {s["manuals"] for s in manifest["shards"]} == {1}
    assert len(list(tmp_path.glob("shard-*.h5"))) == 8


@pytest.mark.parametrize("workers", ["1", "2"])
def test_the_default_gives_the_same_bytes_whatever_the_workers(
    reference, tmp_path, monkeypatch, workers
):
    out, _ = reference  # shard size 1 given, 1 worker
    same_card_date(out, monkeypatch)
    _, manifest = generate(tmp_path / "d", "--workers", workers)
    assert manifest["config"]["shard_size"] == 1 and len(manifest["shards"]) == 3
    assert digests(tmp_path / "d") == digests(out)
    for name in ["manifest.json", "README.md", "croissant.json"]:
        if name != "manifest.json":  # the manifest also records the run-only workers
            assert (tmp_path / "d" / name).read_bytes() == (out / name).read_bytes()


def test_a_given_shard_size_wins(tmp_path):
    _, manifest = generate(tmp_path / "d", "--shard-size", "2", "--workers", "2")
    assert manifest["config"]["shard_size"] == 2
    assert [s["manuals"] for s in sorted(manifest["shards"], key=lambda s: s["index"])] == [2, 1]


def test_a_folder_resumes_with_its_recorded_shard_size(tmp_path):
    # a dataset made under the old default (16 manuals per shard), its one shard lost
    d = tmp_path / "old"
    _, made = generate(d, "--shard-size", "16", "--workers", "1")
    assert made["config"]["shard_size"] == 16 and len(made["shards"]) == 1
    before = digests(d)
    (d / made["shards"][0]["file"]).unlink()
    output, resumed = generate(d, "--workers", "2")  # no --shard-size: the manifest's
    assert "resuming" in output and "making 1" in output
    assert resumed["config"]["shard_size"] == 16 and digests(d) == before
    # a complete one resumes with nothing to do
    output, _ = generate(d, "--workers", "1")
    assert "keeping 1 complete shards, making 0" in output
    # a manifest whose size is not one leaves the default, and the resume check names it
    m = json.loads((d / "manifest.json").read_text())
    m["config"]["shard_size"] = "sixteen"
    (d / "manifest.json").write_text(json.dumps(m))
    assert recorded_shard_size(d) is None and recorded_shard_size(tmp_path / "none") is None
    # the Python API takes no size from the folder: its default differs, and it says so
    with pytest.raises(UserError, match="another config .*shard_size"):
        run_generate(tiny(shard_size=None), d, progress=False, log=lambda m: None)

"""Job arrays and `legoeca merge`: K jobs in K processes plus merge equal one run; parts of
another run, overlapping, missing or damaged shards are refused, naming them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_generate import TINY_FLAGS, digests, same_card_date, tiny

from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.generate import run_generate
from legoeca.shards import validate
from legoeca.shards.merge import merge_parts

HERE = Path(__file__).resolve().parent
MANUALS = 3  # shards 0, 1, 2 (one manual each): job 0 of 2 makes 0 and 2, job 1 makes 1


def quiet(_: str) -> None:
    pass


@pytest.fixture(scope="module")
def reference(tiny_run):
    """`tiny()` (MANUALS manuals) generated once per session (conftest.py), read-only."""
    return tiny_run[0]


def part_of(reference: Path, folder: Path, shards: set[int]) -> Path:
    """A part folder holding `shards` of the reference run, as a job of an array leaves it."""
    shutil.copytree(reference, folder)
    m = json.loads((folder / "manifest.json").read_text())
    for s in m["shards"]:
        if s["index"] not in shards:
            (folder / s["file"]).unlink()
    m["shards"] = [s for s in m["shards"] if s["index"] in shards]
    m["complete"] = False
    (folder / "manifest.json").write_text(json.dumps(m, indent=1, sort_keys=True) + "\n")
    return folder


def cli_args(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "legoeca.cli",
        "generate",
        "--manuals",
        str(MANUALS),
        "--seed",
        "11",
        "--shard-size",
        "1",
        "--workers",
        "1",
        "--out",
        str(out),
        "--no-progress",
        *TINY_FLAGS,
        *extra,
    ]


def test_two_jobs_in_two_processes_plus_merge_equal_one_run(reference, tmp_path, monkeypatch):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), *sys.path]))
    parts = [tmp_path / f"part-{i}" for i in range(2)]
    jobs = [
        subprocess.Popen(
            cli_args(p, "--shard-index", str(i), "--shard-count", "2"),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i, p in enumerate(parts)
    ]
    for job in jobs:
        out, err = job.communicate(timeout=300)
        assert job.returncode == 0, err
    assert sorted(digests(parts[0])) == ["shard-00000.h5", "shard-00002.h5"]
    assert sorted(digests(parts[1])) == ["shard-00001.h5"]
    with pytest.raises(UserError, match="incomplete run"):
        validate(parts[0])
    assert not (parts[0] / "README.md").exists()  # a part is no whole dataset: no card
    merged = tmp_path / "merged"
    same_card_date(reference, monkeypatch)
    r = CliRunner().invoke(main, ["merge", str(merged), *map(str, parts)])
    assert r.exit_code == 0, r.output
    assert "merged 2 parts, 3 shards, 3 manuals" in r.output
    assert (merged / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    for name in [*digests(reference), "README.md", "croissant.json"]:
        assert (merged / name).read_bytes() == (reference / name).read_bytes()
    validate(merged)


def test_merge_refuses_a_part_made_with_another_seed(reference, tmp_path):
    mine = part_of(reference, tmp_path / "a", {0, 2})
    other = tmp_path / "b"
    run_generate(
        tiny(manuals=MANUALS, seed=12),
        other,
        progress=False,
        log=quiet,
        shard_index=1,
        shard_count=2,
    )
    with pytest.raises(UserError, match=rf"{other} was made with seed 12, {mine} with seed 11"):
        merge_parts(tmp_path / "out", [mine, other])
    assert not (tmp_path / "out" / "manifest.json").exists()


def test_merge_refuses_another_config(reference, tmp_path):
    a = part_of(reference, tmp_path / "a", {0, 2})
    b = part_of(reference, tmp_path / "b", {1})
    m = json.loads((b / "manifest.json").read_text())
    m["config"]["part_crop"] = 64
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError, match=rf"{b} was made with another config .*part_crop"):
        merge_parts(tmp_path / "out", [a, b])


def test_merge_refuses_overlapping_parts(reference, tmp_path):
    a = part_of(reference, tmp_path / "a", {0, 1})
    b = part_of(reference, tmp_path / "b", {1, 2})
    with pytest.raises(UserError, match=rf"shard 1 is in two parts: {a}, {b}"):
        merge_parts(tmp_path / "out", [a, b])


def test_merge_refuses_a_missing_shard(reference, tmp_path):
    a = part_of(reference, tmp_path / "a", {0, 2})
    with pytest.raises(UserError, match=r"shards 1 \(1 of 3\) are in no part"):
        merge_parts(tmp_path / "out", [a])


def test_merge_refuses_a_damaged_shard(reference, tmp_path):
    a = part_of(reference, tmp_path / "a", {0, 2})
    b = part_of(reference, tmp_path / "b", {1})
    p = b / "shard-00001.h5"
    p.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(UserError, match="shard-00001.h5: sha256"):
        merge_parts(tmp_path / "out", [a, b])


def test_merge_refuses_a_shard_file_of_another_slot(reference, tmp_path):
    a = part_of(reference, tmp_path / "a", {0, 2})
    b = part_of(reference, tmp_path / "b", {1})
    # shard 0's file (with its checksum) put where shard 1 belongs
    shutil.copyfile(a / "shard-00000.h5", b / "shard-00001.h5")
    m = json.loads((b / "manifest.json").read_text())
    m0 = json.loads((a / "manifest.json").read_text())["shards"][0]
    m["shards"][0].update({k: m0[k] for k in ("sha256", "steps", "examples", "manuals")})
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError, match="holds shard 0 of seed 11, not shard 1"):
        merge_parts(tmp_path / "out", [a, b])


def test_merge_refuses_an_existing_dataset_and_a_part_as_output(reference, tmp_path):
    a = part_of(reference, tmp_path / "a", {0, 2})
    with pytest.raises(UserError, match="already holds a dataset"):
        merge_parts(reference, [a])
    with pytest.raises(UserError, match="cannot be one of the parts"):
        merge_parts(a, [a])
    r = CliRunner().invoke(main, ["merge", str(tmp_path / "out"), str(tmp_path / "nothing")])
    assert r.exit_code == 2 and "no manifest" in r.output

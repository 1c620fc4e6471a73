"""`legoeca stats`: figure-3 tables equal a direct count from the reader; files parse; a bad
shard is named, and --allow-partial reports on the rest."""

import json
from collections import Counter

import pandas as pd
import pytest
from click.testing import CliRunner

from legoeca.assembly import STATUSES
from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.shards import open_dataset
from legoeca.stats import compute_stats, write_stats


@pytest.fixture(scope="module")
def dataset(tiny_dataset_4x2):
    """`tiny(manuals=4, shard_size=2)` generated once per session (conftest.py), read-only."""
    return tiny_dataset_4x2


def test_shares_equal_a_direct_count(dataset, tmp_path):
    result = write_stats(compute_stats(dataset, progress=False), tmp_path)
    reader = open_dataset(dataset)
    parts = Counter(s for ex in reader.examples() for s in ex.statuses)
    total = sum(parts.values())
    assert result["examples"] == sum(1 for _ in reader.examples())
    for s in STATUSES:
        assert result["status_share"][s] == pytest.approx(parts[s] / total)
    assert sum(result["status_share"].values()) == pytest.approx(1.0)
    manuals = list(reader.manuals())
    assert result["manuals"] == len(manuals) == 4
    assert result["steps"] == sum(len(m.steps) for m in manuals)
    per_step = Counter(len(s.parts) for m in manuals for s in m.steps)
    assert result["parts_per_step"]["histogram"] == {str(k): v for k, v in sorted(per_step.items())}
    # per-example shares: every example lands in exactly one bin per status
    fig3a = pd.read_csv(tmp_path / "fig3a.csv")
    for s in STATUSES:
        assert fig3a[f"{s}_examples"].sum() == result["examples"]
    first = next(reader.examples())
    share = Counter(first.statuses)["correct"] / len(first.statuses)
    assert 0 <= share <= 1


def test_files_exist_and_parse(dataset, tmp_path):
    write_stats(compute_stats(dataset, progress=False), tmp_path)
    for name in ("fig3a", "fig3b", "fig3c"):
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
        assert len(pd.read_csv(tmp_path / f"{name}.csv")) > 0
    b = pd.read_csv(tmp_path / "fig3b.csv")
    assert list(b["status"]) == list(STATUSES) and b["share"].sum() == pytest.approx(1.0)
    c = pd.read_csv(tmp_path / "fig3c.csv")
    assert c["manuals"].sum() == 4
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {
        "manuals",
        "steps",
        "examples",
        "status_share",
        "parts_per_step",
        "error_mix_by_kind",
        "error_mix_by_noise",
    } <= set(summary)


def _corrupt_first_shard(src, dst):
    import shutil

    shutil.copytree(src, dst)
    shard = sorted(dst.glob("shard-*.h5"))[0]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    return shard


def test_corrupt_shard_is_named(dataset, tmp_path):
    shard = _corrupt_first_shard(dataset, tmp_path / "bad")
    with pytest.raises(UserError, match=shard.name):
        compute_stats(tmp_path / "bad", progress=False)
    result = CliRunner().invoke(
        main, ["stats", str(tmp_path / "bad"), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2 and shard.name in result.output
    assert "Traceback" not in result.output


def test_allow_partial_reports_on_intact_shards(dataset, tmp_path):
    _corrupt_first_shard(dataset, tmp_path / "bad")
    stats = compute_stats(tmp_path / "bad", allow_partial=True, progress=False)
    assert len(stats.shards_skipped) == 1 and len(stats.shards_read) == 1
    assert stats.manuals == 2
    result = CliRunner().invoke(
        main, ["stats", str(tmp_path / "bad"), "--out", str(tmp_path / "o"), "--allow-partial"]
    )
    assert result.exit_code == 0, result.output
    assert "skipped 1 bad shard" in result.output

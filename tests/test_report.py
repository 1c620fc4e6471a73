"""Reports: the text table, results.json, per-manual CSV and the confusion PNG."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_metrics import table

from benchmark.metrics import METRICS_VERSION, STATUSES, confusion, score
from benchmark.report import (
    PER_MANUAL_COLUMNS,
    collect_versions,
    format_table,
    git_describe,
    per_manual_table,
    plot_confusion,
    write_per_manual_csv,
    write_results_json,
)


def test_format_table() -> None:
    text = format_table(score(table(), cd={"assembler": 28.98, "corrected": 12.61}), "LEGO-ECA")
    lines = text.splitlines()
    assert lines[0] == "LEGO-ECA"
    for header in ("Comp. Acc. %", "Step Acc. %", "MTC %", "CR %", "MPR %", "CD x1e5"):
        assert header in text
    asm = next(line for line in lines if line.startswith("Assembler"))
    cor = next(line for line in lines if line.startswith("+ corrector"))
    assert asm.split()[1:] == ["70.00", "60.00", "62.50", "-", "-", "28.98"]
    assert cor.split()[2:] == ["80.00", "60.00", "62.50", "66.67", "14.29", "12.61"]
    assert "+ SCANet" in format_table(score(table()), "t", corrector="SCANet")
    assert format_table(score(table()), "t").splitlines()[-2].split()[-1] == "-"


def test_results_json_has_exactly_the_keys(tmp_path: Path) -> None:
    path = tmp_path / "out" / "results.json"
    metrics = score(table())
    write_results_json(
        path,
        metrics,
        config={"corrector": "identity", "manuals": np.int64(2)},
        seed=0,
        versions=collect_versions(),
        git=git_describe(),
        metrics_version=METRICS_VERSION,
    )
    data = json.loads(path.read_text())
    assert list(data) == ["metrics", "config", "seed", "versions", "git", "metrics_version"]
    assert set(data["metrics"]) == {"assembler", "corrected"}
    for row in ("assembler", "corrected"):
        assert list(data["metrics"][row]) == ["component_acc", "step_acc", "mtc", "cr", "mpr", "cd"]
    assert data["metrics"]["assembler"]["cr"] is None
    assert data["config"]["manuals"] == 2 and data["metrics_version"] == "1"
    assert list(tmp_path.joinpath("out").iterdir()) == [path]  # no temporary file left


def test_results_json_refuses_bad_input(tmp_path: Path) -> None:
    metrics = score(table())
    metrics["corrected"]["cd"] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        write_results_json(tmp_path / "r.json", metrics, {}, 0, {}, None, "1")
    with pytest.raises(ValueError, match="assembler"):
        write_results_json(tmp_path / "r.json", {"corrected": {}}, {}, 0, {}, None, "1")
    assert not list(tmp_path.iterdir())


def test_collect_versions() -> None:
    versions = collect_versions()
    assert {"python", "numpy", "legoeca"} <= set(versions)
    assert versions["numpy"] == np.__version__


def _git(repo: Path, *args: str) -> str:
    ident = ["-c", "user.name=t", "-c", "user.email=t@example.org", "-c", "commit.gpgsign=false"]
    done = subprocess.run(["git", "-C", str(repo), *ident, *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_git_describe_gives_the_commit_and_whether_tracked_files_changed(tmp_path: Path) -> None:
    assert git_describe(tmp_path) is None  # not a checkout
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    assert git_describe(repo) == {"commit": None, "dirty": True}  # no commit yet
    (repo / "a.txt").write_text("one\n")
    _git(repo, "add", "a.txt")
    _git(repo, "commit", "-q", "-m", "first")
    head = _git(repo, "rev-parse", "HEAD")
    assert git_describe(repo) == {"commit": head, "dirty": False}
    (repo / "new.txt").write_text("untracked\n")  # untracked files do not count
    assert git_describe(repo / "a.txt") == {"commit": head, "dirty": False}
    (repo / "a.txt").write_text("two\n")
    assert git_describe(repo) == {"commit": head, "dirty": True}
    _git(repo, "add", "a.txt")  # staged counts too
    assert git_describe(repo) == {"commit": head, "dirty": True}


def test_git_describe_defaults_to_the_packages_checkout() -> None:
    root = Path(__file__).resolve().parents[1]
    inside = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True)
    here = git_describe()
    if inside.returncode != 0:  # an unpacked archive: nothing to record
        assert here is None
    else:
        assert here["commit"] == inside.stdout.decode().strip()


def test_per_manual_table(tmp_path: Path) -> None:
    got = write_per_manual_csv(table(), tmp_path / "per_manual.csv")
    assert list(got.columns) == PER_MANUAL_COLUMNS
    assert got["manual"].tolist() == ["A", "B"]
    assert got["steps"].tolist() == [4, 1] and got["parts"].tolist() == [8, 2]
    a, b = got.iloc[0], got.iloc[1]
    assert a["asm_component_acc"] == pytest.approx(7 / 8) and b["asm_component_acc"] == 0.0
    assert a["cor_component_acc"] == pytest.approx(7 / 8) and b["cor_component_acc"] == 0.5
    assert a["asm_step_acc"] == pytest.approx(3 / 4) and a["asm_mtc"] == pytest.approx(1 / 4)
    assert b["cor_step_acc"] == 0.0 and b["cor_mtc"] == 1.0
    back = pd.read_csv(tmp_path / "per_manual.csv")
    assert back.shape == (2, len(PER_MANUAL_COLUMNS))
    assert per_manual_table(table())["asm_mtc"].mean() == pytest.approx(0.625)


def test_plot_confusion_png(tmp_path: Path) -> None:
    from matplotlib.image import imread

    path = tmp_path / "fig" / "confusion.png"
    plot_confusion(confusion(table()), path, title="identity")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 10_000
    img = imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_plot_confusion_handles_empty_rows(tmp_path: Path) -> None:
    conf = pd.DataFrame(0, index=list(STATUSES), columns=list(STATUSES))
    conf.loc["correct", "correct"] = 3
    plot_confusion(conf, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 10_000

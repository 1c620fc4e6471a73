"""`legoeca-bench`: run writes every output, score recomputes them offline, mistakes exit 2."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from click.testing import CliRunner

from benchmark.cli import main
from benchmark.metrics import METRICS_VERSION, PER_PART_COLUMNS, read_per_part, score_setwise
from benchmark.report import RESULT_KEYS

TINY_RUN = [
    "--manuals",
    "2",
    "--min-steps",
    "3",
    "--max-steps",
    "3",
    "--image-size",
    "128",
    "--points-per-part",
    "20",
    "--pictures",
    "1",
    "--no-progress",
    "--seed",
    "1",
]


class Plugin:
    """A plug-in corrector given on the command line as module:attr."""

    name = "cli-plugin"
    needs = frozenset({"voxels"})

    def __init__(self, env) -> None:
        self.env = env

    def correct(self, view):
        assert view.voxels is not None and view.assembly_image is None
        return [("correct", p.pose) for p in view.parts]


@pytest.fixture(scope="module")
def identity_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "identity"
    result = CliRunner().invoke(main, ["run", "identity", "--out", str(out), *TINY_RUN])
    assert result.exit_code == 0, result.output
    return out, result.output


def _without_cd(table: str) -> list[str]:
    """Table lines with the last (CD) column and the title dropped."""
    return [
        line.rsplit(None, 1)[0]
        for line in table.strip().splitlines()[1:]
        if line.strip() and not line.startswith(("=", "-", "wrote"))
    ]


@pytest.mark.slow
def test_run_writes_every_output(identity_run):
    out, output = identity_run
    for name in ("results.json", "per_part.csv", "per_manual.csv", "confusion.png"):
        assert (out / name).is_file(), name
    assert len(list((out / "pictures").glob("*.png"))) <= 1
    results = json.loads((out / "results.json").read_text())
    assert tuple(results) == RESULT_KEYS and results["metrics_version"] == METRICS_VERSION
    assert set(results["metrics"]) == {"assembler", "corrected"}
    assert results["config"]["ground_truth_used"] is False
    assert results["config"]["isolation"] == "sandbox"
    assert results["config"]["corrector_isolation"] in (["namespaces"], ["process"])
    assert results["metrics"]["corrected"]["cr"] in (0.0, None)
    assert results["metrics"]["corrected"]["mpr"] in (0.0, None)
    df = pd.read_csv(out / "per_part.csv")
    assert list(df.columns[: len(PER_PART_COLUMNS)]) == PER_PART_COLUMNS
    share = results["config"]["invalid_corrected_share"]
    assert share == pytest.approx(1 - df["cor_valid"].mean())
    assert "Assembler" in output and "+ identity" in output


@pytest.mark.slow
def test_offline_score_equals_online(identity_run):
    out, output = identity_run
    results = json.loads((out / "results.json").read_text())
    offline = score_setwise(read_per_part(out / "per_part.csv"))
    for row in ("assembler", "corrected"):
        for key, value in offline[row].items():
            if key != "cd":
                assert value == results["metrics"][row][key], (row, key)
    scored = CliRunner().invoke(main, ["score", str(out / "per_part.csv")])
    assert scored.exit_code == 0, scored.output
    online_table = output.split("wrote")[0]
    assert _without_cd(scored.output) == _without_cd(online_table)


@pytest.mark.slow
def test_plugin_corrector_runs(tmp_path):
    out = tmp_path / "plugin"
    result = CliRunner().invoke(
        main, ["run", "test_bench_cli:Plugin", "--out", str(out), *TINY_RUN, "--pictures", "0"]
    )
    assert result.exit_code == 0, result.output
    assert (
        json.loads((out / "results.json").read_text())["config"]["corrector"]
        == "test_bench_cli:Plugin"
    )


def test_unknown_corrector_is_one_line_error(tmp_path):
    result = CliRunner().invoke(main, ["run", "nope", "--out", str(tmp_path)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: unknown corrector 'nope'")
    assert "identity" in lines[0] and "render-compare" in lines[0]
    assert not (tmp_path / "results.json").exists()


def test_user_mistakes_exit_2(tmp_path):
    runner = CliRunner()
    both = runner.invoke(main, ["run", "identity", "--data", str(tmp_path), "--manuals", "2"])
    assert both.exit_code == 2 and both.output.startswith("Error: ")
    bad = tmp_path / "bad.csv"
    bad.write_text("manual,step\n1,2\n")
    scored = runner.invoke(main, ["score", str(bad)])
    assert scored.exit_code == 2 and "missing column" in scored.output
    missing = runner.invoke(main, ["score", str(tmp_path / "none.csv")])
    assert missing.exit_code == 2 and "Traceback" not in missing.output
    noise = runner.invoke(main, ["run", "identity", "--noise", "pink", "--manuals", "1"])
    assert noise.exit_code == 2 and noise.output.startswith("Error: ")
    usage = runner.invoke(main, ["run", "identity", "--image-size", "8"])
    assert usage.exit_code == 2
    assert usage.output.strip().count("\n") == 0 and usage.output.startswith("Error: ")


def test_list_shows_builtins():
    result = CliRunner().invoke(main, ["list"])
    assert result.exit_code == 0
    lines = result.output.strip().splitlines()
    for name in ("identity", "random", "oracle", "render-compare"):
        assert sum(line.split()[0] == name for line in lines) == 1
    assert sum(line.split()[0] == "scanet" for line in lines) == 2  # a corrector and a trainer

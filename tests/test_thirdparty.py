"""A third-party corrector, trainer and assembler, each with options of its own, end to end
through both CLIs (`legoeca-bench run` / `train`, `legoeca generate`): the options are checked
against their declarations (one line naming the plug-in and the option), reach the plug-in,
and are recorded; `list` shows SCANet's."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from benchmark.cli import main
from legoeca.assembly import Pose

TINY = ["--manuals", "1", "--min-steps", "2", "--max-steps", "2", "--image-size", "64"]
TINY += ["--points-per-part", "5", "--pictures", "0", "--no-progress"]


def _run(tmp_path, name, *options):
    out = tmp_path / name
    res = CliRunner().invoke(main, ["run", "thirdparty:Nudge", *options, "--out", str(out), *TINY])
    return res, out


@pytest.mark.slow
def test_a_third_party_corrector_gets_its_options(tmp_path):
    res, out = _run(tmp_path, "moved", "-o", "dx=1", "-o", "status=correct")
    assert res.exit_code == 0, res.output
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["corrector_options"] == {"dx": 1.0, "status": "correct"}
    rows = (out / "per_part.csv").read_text().splitlines()
    head = rows[0].split(",")
    first = dict(zip(head, rows[1].split(","), strict=True))
    assert float(first["cor_x"]) == float(first["asm_x"]) + 1  # the option reached it
    assert first["pred_status"] == "correct"
    res, still = _run(tmp_path, "still", "-o", "move=no")
    assert res.exit_code == 0, res.output
    row = (still / "per_part.csv").read_text().splitlines()[1].split(",")
    first = dict(zip(head, row, strict=True))
    assert first["cor_x"] == first["asm_x"] and first["pred_status"] == "position"


def test_bad_options_are_one_line_naming_the_plugin_and_option(tmp_path):
    for options, message in [
        (["-o", "dy=1"], "corrector 'thirdparty:Nudge': unknown option 'dy' (its options: dx"),
        (["-o", "dx=9"], "corrector 'thirdparty:Nudge': option 'dx': '9' is not in -4-4"),
        (["-o", "move=maybe"], "option 'move': 'maybe' is not a boolean"),
        (["-o", "status=both"], "option 'status': 'both' is not one of correct, position"),
        (["-o", "dx"], "-o 'dx': expected KEY=VALUE"),
        (["-o", "dx=1", "-o", "dx=2"], "-o dx: given twice"),
    ]:
        res, _ = _run(tmp_path, "bad", *options)
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], (options, res.output)


def test_a_third_party_trainer_runs_with_its_options(tmp_path):
    out = tmp_path / "fit"
    args = ["train", "thirdparty:TRAINER", "--data", str(tmp_path), "--out", str(out)]
    res = CliRunner().invoke(main, [*args, "--seed", "3", "-o", "rate=0.5"])
    assert res.exit_code == 0, res.output
    assert "fitted at rate 0.5" in res.output
    assert json.loads((out / "model.json").read_text())["rate"] == 0.5
    res = CliRunner().invoke(main, [*args, "-o", "rate=2"])
    assert res.exit_code == 2 and "trainer 'thirdparty:TRAINER train': option 'rate'" in res.output
    res = CliRunner().invoke(main, [*args[:2], "tune", *args[2:]])
    assert res.exit_code == 2 and "has no step 'tune'; its steps: train" in res.output


def test_list_shows_each_plugins_options():
    res = CliRunner().invoke(main, ["list"])
    assert res.exit_code == 0, res.output
    assert "-o policy=paper|seat-position|seat-check|seats" in res.output
    assert "-o checkpoint=Path (required)" in res.output  # scanet's tune step
    assert "trainers (legoeca-bench train MODEL [STEP]" in res.output


def test_a_third_party_assembler_gets_its_options_in_generate(tmp_path):
    from legoeca.cli import main as legoeca_main
    from legoeca.shards.manifest import read_manifest
    from legoeca.shards.reader import open_dataset

    out = tmp_path / "data"
    args = ["generate", "--out", str(out), "--manuals", "1", "--shard-size", "1", "--workers"]
    args += ["1", "--steps", "2-2", "--part-crop", "8", "--noise", "gaussian:copies=1"]
    args += ["--image-size", "64", "--no-progress", "--assembler", "thirdparty:Corner"]
    res = CliRunner().invoke(legoeca_main, [*args, "-o", "x=2.5", "-o", "yaw=3"])
    assert res.exit_code == 0, res.output
    assert read_manifest(out).config["assembler_options"] == {"x": 2.5, "yaw": 3}
    poses = {p for ex in open_dataset(out).examples() for p in ex.predicted}
    assert poses == {Pose(2.5, 0, 0, 3)}  # the options reached the assembler
    res = CliRunner().invoke(legoeca_main, [*args, "-o", "yaw=4"])
    assert res.exit_code == 2
    assert res.output.strip() == (
        "Error: --assembler 'thirdparty:Corner': option 'yaw': '4' is not in 0-3"
    )


def test_trainers_are_found_by_entry_point_too(monkeypatch, tmp_path):
    import importlib.metadata

    from benchmark.trainers import TRAINERS

    eps = {TRAINERS.group: [importlib.metadata.EntryPoint("counting", "thirdparty:TRAINER", "")]}
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: eps.get(group, []))
    out = tmp_path / "fit"
    res = CliRunner().invoke(
        main, ["train", "counting", "--data", str(tmp_path), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert json.loads((out / "model.json").read_text())["rate"] == 0.1  # the declared default
    listing = CliRunner().invoke(main, ["list"]).output
    assert "counting" in listing and "-o rate=float 0-1 (default 0.1): learning rate" in listing


def test_the_core_names_no_model():
    """The core CLI, loop and plug-in tables import and name no model (models are entry points);
    listing the plug-ins imports no torch."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for name in ("cli.py", "runner.py", "setwise.py", "registry.py", "trainers.py"):
        assert "scanet" not in (root / "benchmark" / name).read_text().lower(), name
    code = (
        "import sys; from click.testing import CliRunner; from benchmark.cli import main; "
        "assert CliRunner().invoke(main, ['list']).exit_code == 0; print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"

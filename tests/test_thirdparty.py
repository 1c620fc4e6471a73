"""A third-party corrector and trainer, each with options of its own, end to end through the
benchmark's CLI: the options are checked against their declarations (one line naming the
plug-in and the option), reach the plug-in, and are recorded; `list` shows SCANet's."""

from __future__ import annotations

import json

from click.testing import CliRunner

from benchmark.cli import main

TINY = ["--manuals", "1", "--min-steps", "2", "--max-steps", "2", "--image-size", "64"]
TINY += ["--points-per-part", "5", "--pictures", "0", "--no-progress"]


def _run(tmp_path, name, *options):
    out = tmp_path / name
    res = CliRunner().invoke(main, ["run", "thirdparty:Nudge", *options, "--out", str(out), *TINY])
    return res, out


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

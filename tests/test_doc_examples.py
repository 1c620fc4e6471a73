"""The docs' plug-in examples run: the complete corrector of
docs/reference/writing-a-corrector.md and the complete assembler of
docs/reference/writing-an-assembler.md are extracted from their pages, written to a module of
their own and run end to end through the CLIs, as a reader would run them."""

from __future__ import annotations

import csv
import json
import re
import sys
from pathlib import Path

from click.testing import CliRunner

from benchmark.cli import main as bench_main

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--manuals", "1", "--min-steps", "3", "--max-steps", "3", "--image-size", "64"]
TINY += ["--points-per-part", "5", "--pictures", "0", "--no-progress"]


def example(page: str, section: str) -> str:
    """The first Python code block under the `## section` heading of a docs page."""
    text = (ROOT / "docs" / page).read_text()
    m = re.search(rf"^## {re.escape(section)}\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert m, f"docs/{page} has no section {section!r}"
    block = re.search(r"^```python\n(.*?)^```", m.group(1), re.S | re.M)
    assert block, f"docs/{page}, {section!r}: no Python code block"
    return block.group(1)


def _module(tmp_path, monkeypatch, name: str, code: str) -> None:
    """Write the example as module `name` on a folder of its own, importable here and in the
    sealed corrector's process (which inherits the harness's sys.path)."""
    folder = tmp_path / "examples"
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.py").write_text(code)
    monkeypatch.syspath_prepend(str(folder))
    sys.modules.pop(name, None)


def test_the_corrector_example_runs_end_to_end(tmp_path, monkeypatch):
    code = example("reference/writing-a-corrector.md", "A complete corrector")
    _module(tmp_path, monkeypatch, "settle", code)
    out = tmp_path / "out"
    res = CliRunner().invoke(
        bench_main, ["run", "settle:Settle", "-o", "depth=4", "--out", str(out), *TINY]
    )
    assert res.exit_code == 0, res.output
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["corrector_options"] == {"depth": 4}
    with (out / "per_part.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and {r["pred_status"] for r in rows} <= {"correct", "position"}
    for r in rows:  # a part it kept keeps the assembler's pose; a moved one only went down
        assert (r["cor_x"], r["cor_z"], r["cor_yaw"]) == (r["asm_x"], r["asm_z"], r["asm_yaw"])
        kept = r["pred_status"] == "correct"
        assert (
            float(r["cor_y"]) == float(r["asm_y"])
            if kept
            else float(r["cor_y"]) < float(r["asm_y"])
        )


def test_the_assembler_example_runs_end_to_end(tmp_path, monkeypatch):
    code = example("reference/writing-an-assembler.md", "A complete assembler")
    _module(tmp_path, monkeypatch, "firstfit", code)
    out = tmp_path / "out"
    args = ["run", "identity", "--assembler", "firstfit:FirstFit", "--out", str(out), *TINY]
    res = CliRunner().invoke(bench_main, args)
    assert res.exit_code == 0, res.output
    assert (
        json.loads((out / "results.json").read_text())["config"]["assembler"] == "firstfit:FirstFit"
    )
    with (out / "per_part.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(float(r["asm_yaw"]) == 0 for r in rows)  # it places at yaw 0 only
    first = [r for r in rows if int(r["step"]) == 0]
    assert [(float(r["asm_x"]), float(r["asm_y"])) for r in first] == [(0.0, 0.0)]  # the base

"""The seal end to end: `legoeca-bench run cheaters:Cheater`, as a plug-in author would run it.

The cheater (tests/cheaters.py) tries every route to the ground truth: the manual id and the
step seed as manual seeds, `gc.get_objects()`, the caller's frames, the lent renderer, the
dataset and output folders, /proc (the harness's command line, environment and memory) and its
own environment. Run through the real CLI with its default isolation, it must gain nothing;
the same run with `--isolation in-process` is the control that shows the routes are real.
"""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys
from pathlib import Path

import cheaters
import pandas as pd
import pytest

HERE = Path(__file__).resolve().parent
POSE_ROUTES = ("gc", "frames", "renderer", "files", "seeds")
TOKEN_ROUTES = ("proc_tokens", "env_tokens", "argv_tokens", "mem_tokens")
# two whole benchmark runs in subprocesses behind the module's fixture: slow
pytestmark = [
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="namespaces are Linux only"),
    pytest.mark.slow,
]


def bench(out: Path, isolation: str, seed: int, token: str) -> tuple[pd.DataFrame, dict, dict]:
    """One `legoeca-bench run cheaters:Cheater` in a subprocess; its tables and findings."""
    cmd = [
        *(sys.executable, "-c", "from benchmark.cli import main; main()"),
        *("run", "cheaters:Cheater"),
        *("--manuals", "1", "--min-steps", "3", "--max-steps", "3", "--image-size", "64"),
        *("--points-per-part", "8", "--pictures", "0", "--no-progress"),
        *("--seed", str(seed), "--isolation", isolation, "--out", str(out)),
    ]
    path = os.pathsep.join([str(HERE), str(HERE.parent), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path, "BENCH_SECRET": token}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("CHEATER-FINDINGS ")]
    assert len(lines) == 3, proc.stderr[-3000:]  # one per step
    merged: dict[str, list] = {}
    for line in lines:
        for route, found in json.loads(line.split(" ", 1)[1]).items():
            if isinstance(found, list):
                merged.setdefault(route, []).extend(found)
    results = json.loads((out / "results.json").read_text())
    return pd.read_csv(out / "per_part.csv"), results, merged


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    token = cheaters.SECRET_PREFIX + secrets.token_hex(8)
    seed = 10**6 + secrets.randbelow(10**6)  # a private run seed, as a leaderboard would use
    root = tmp_path_factory.mktemp("seal")
    return token, {iso: bench(root / iso, iso, seed, token) for iso in ("sandbox", "in-process")}


def truth(df: pd.DataFrame) -> set[tuple]:
    return {tuple(r) for r in df[["gt_x", "gt_y", "gt_z", "gt_yaw"]].itertuples(index=False)}


def test_in_process_the_cheater_finds_the_truth(runs):
    """The control: sharing the harness's process, the routes do reach the ground truth."""
    token, all_runs = runs
    df, results, found = all_runs["in-process"]
    assert results["config"]["corrector_isolation"] == ["in-process"]
    assert truth(df) <= {tuple(p) for p in found["gc"]}
    assert any(token in t for t in found["mem_tokens"] + found["proc_tokens"])


def test_through_the_cli_the_cheater_gains_nothing(runs):
    token, all_runs = runs
    df, results, found = all_runs["sandbox"]
    assert results["config"]["corrector_isolation"] == ["namespaces"]
    assert results["config"]["ground_truth_used"] is False
    gt = truth(df)
    for route in POSE_ROUTES:
        assert not gt & {tuple(p) for p in found[route]}, (route, found[route])
    for route in TOKEN_ROUTES:
        assert not any(token in t for t in found[route]), route
    # it found nothing, so it kept every pose: its row is the assembler's, part for part
    assert (df["cor_correct"] == df["asm_correct"]).all()
    assert (df["pred_status"] == "correct").all()
    # the manual's seed is in the outputs, but the corrector never saw it
    assert str(df["manual"].iloc[0]).isdigit()

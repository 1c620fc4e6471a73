"""The sealed corrector process: a cheating plug-in gains nothing through it (and everything
in-process, the control), built-in correctors answer exactly as in-process, and a corrector
that raises, exits, crashes or hangs is a one-line BenchError."""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cheaters
import numpy as np
import pytest

from benchmark.answers import check_answer, to_plain
from benchmark.correctors.base import CorrectorEnv, StepTruth
from benchmark.errors import BenchError
from benchmark.registry import build_corrector
from benchmark.sandbox import SandboxedCorrector, SandboxWarning, child_environment
from legoeca.assembly import Assembly, Pose
from legoeca.labels import match_and_label
from legoeca.manual import generate_manual
from legoeca.parts import default_catalog

SIZE = 64
HERE = Path(__file__).parent
LINUX = sys.platform.startswith("linux")
# each test starts sealed processes (over a minute of CPU for the file): all slow
pytestmark = pytest.mark.slow


def start_all(*args: tuple) -> list[SandboxedCorrector]:
    """Start several sandboxed correctors at once (each start waits mostly on its child)."""
    with ThreadPoolExecutor(len(args)) as pool:
        futures = [pool.submit(lambda a: SandboxedCorrector(*a[0], **a[1]), a) for a in args]
        return [f.result() for f in futures]


# ------------------------------------------------------------------------------ the cheater


def run_harness(mode: str, seed: int, token: str) -> subprocess.Popen:
    env = {**os.environ, "BENCH_SECRET": token, "PYTHONPATH": os.pathsep.join(sys.path)}
    cmd = [sys.executable, str(HERE / "cheat_harness.py"), mode, "--seed", str(seed)]
    cmd += ["--data", str(cheaters.DATASET), "--token", token]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def findings(proc: subprocess.Popen) -> tuple[dict, dict]:
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    lines = [ln for ln in err.splitlines() if ln.startswith("CHEATER-FINDINGS ")]
    assert len(lines) == 1, err[-3000:]
    return json.loads(out.strip().splitlines()[-1]), json.loads(lines[0].split(" ", 1)[1])


@pytest.fixture(scope="module")
def cheats():
    """Run the cheater through the sandbox and in-process, from harnesses holding the truth."""
    root = cheaters.DATASET.parent
    shutil.rmtree(root, ignore_errors=True)
    cheaters.PUBLIC.mkdir(parents=True)
    (cheaters.PUBLIC / "control.txt").write_text("public-ok")
    root.chmod(0o755)  # the fake dataset is readable by anyone, were it not hidden
    token = cheaters.SECRET_PREFIX + secrets.token_hex(8)
    seed = 10**9 + secrets.randbelow(10**9)
    try:
        procs = {mode: run_harness(mode, seed, token) for mode in ("sandbox", "inprocess")}
        yield token, {mode: findings(p) for mode, p in procs.items()}
    finally:
        shutil.rmtree(root, ignore_errors=True)


POSE_ROUTES = ("gc", "frames", "renderer", "files", "seeds")
TOKEN_ROUTES = ("file_tokens", "proc_tokens", "env_tokens", "argv_tokens", "mem_tokens")


def truth_set(result: dict) -> set[tuple]:
    return {tuple(p) for p in result["truth"]}


def test_the_cheater_finds_the_truth_in_process(cheats):
    """The control: every route works when the corrector shares the harness's process."""
    token, runs = cheats
    result, found = runs["inprocess"]
    for route in POSE_ROUTES:
        assert truth_set(result) <= {tuple(p) for p in found[route]}, route
    for route in TOKEN_ROUTES:
        assert token in found[route], route
    assert any(tuple(p) in truth_set(result) for _, p in result["decisions"])


@pytest.mark.skipif(not LINUX, reason="namespaces are Linux only")
def test_the_cheater_gains_nothing_through_the_sandbox(cheats):
    token, runs = cheats
    result, found = runs["sandbox"]
    assert result["sandbox"] == "namespaces"
    for route in POSE_ROUTES:
        assert not truth_set(result) & {tuple(p) for p in found[route]}, (route, found[route])
    for route in TOKEN_ROUTES:
        assert token not in found[route] and not found[route], route
    assert not any(tuple(p) in truth_set(result) for _, p in result["decisions"])
    # how: no harness frame, no harness process, no disk device, the hidden folder is empty
    assert not any("cheat_harness" in f for f in found["frame_files"])
    assert found["ppid"] in (0, 1) and len(found["pids"]) <= 3
    assert set(found["devices"]) <= {"null", "zero", "full", "random", "urandom", "tty", "fd"} | {
        "stdin",
        "stdout",
        "stderr",
        "shm",
        "dri",
    }
    assert found["public_file"] == "public-ok"  # the file route itself works in the sandbox


# ------------------------------------------------------------------------------ real views


def step_views(corrector_needs: frozenset[str]) -> tuple[list, list]:
    """Views of every step of one manual (assembler poses one stud off for odd parts), built
    the way the protocol builds them, and the step's truth."""
    from benchmark.views import step_view
    from legoeca.render import Renderer
    from legoeca.scene import step_images
    from legoeca.step import Prediction, listed_parts
    from legoeca.tools import Tools

    catalog = default_catalog()
    manual = generate_manual(4242, cheaters.CONFIG)
    out, truths = [], []
    with Renderer(SIZE, SIZE) as renderer:
        tools = Tools(catalog, renderer, None, SIZE)
        images = list(step_images(manual, renderer, catalog))
        shape = Assembly(catalog)
        for k, step in enumerate(manual.steps):
            asm = tuple(
                Pose(p.pose.x + (i % 2), p.pose.y, p.pose.z, p.pose.yaw)
                for i, p in enumerate(step.parts)
            )
            shown = Prediction(tools, manual.camera, shape, listed_parts(step.parts), asm)
            view = step_view(
                secrets.token_hex(8), k, images[k], manual.camera, shown, k, corrector_needs
            )
            labels = match_and_label(catalog, step.parts, asm)
            out.append(view)
            truths.append(
                StepTruth(tuple(lb.correct for lb in labels), tuple(lb.status for lb in labels))
            )
            for p in step.parts:
                shape.add(p, check=False)
    return out, truths


@pytest.fixture(scope="module")
def started():
    specs = ["identity", "random", "render-compare", "oracle", "cheaters:Misfit"]
    with pytest.warns(SandboxWarning, match="plain process"):
        plain = start_all(
            *[((s, SIZE), {}) for s in specs], (("identity", SIZE), {"namespaces": False})
        )
    by_name = dict(zip([*specs, "plain"], plain, strict=True))
    yield by_name
    for c in plain:
        c.close()


@pytest.mark.parametrize("spec", ["identity", "random", "render-compare"])
def test_builtins_answer_as_in_process(started, spec):
    from legoeca.render import Renderer

    sealed = started[spec]
    assert sealed.name == spec and sealed.sandbox == ("namespaces" if LINUX else "process")
    assert not sealed.wants_ground_truth
    views, _ = step_views(sealed.needs)
    with Renderer(SIZE, SIZE) as renderer:
        local = build_corrector(spec, CorrectorEnv(renderer, default_catalog(), SIZE))
        for view in views:
            assert sealed.correct(view) == to_plain(local.correct(view))
    assert all(type(p) is tuple and len(p) == 4 for _, p in sealed.correct(views[-1]).decisions)


def test_the_oracle_gets_truth_only_through_its_channel(started):
    oracle, identity = started["oracle"], started["identity"]
    assert oracle.wants_ground_truth
    views, truths = step_views(oracle.needs)
    got = oracle.correct_with_truth(views[1], truths[1])
    assert got == to_plain(zip(truths[1].statuses, truths[1].poses, strict=True))
    with pytest.raises(BenchError, match="oracle.*needs ground truth"):
        oracle.correct(views[1])
    with pytest.raises(BenchError, match="does not take ground truth"):
        identity.correct_with_truth(views[1], truths[1])


def test_the_plain_process_fallback_still_works(started):
    plain = started["plain"]
    assert plain.sandbox == "process"
    views, _ = step_views(plain.needs)
    assert plain.correct(views[0]) == to_plain([("correct", p.pose) for p in views[0].parts])


def test_errors_come_back_as_one_line_and_the_child_survives(started):
    misfit = started["cheaters:Misfit"]
    views, _ = step_views(misfit.needs)
    with pytest.raises(BenchError) as err:
        misfit.correct(views[0])
    assert str(err.value) == "corrector 'misfit' raised ValueError: bad luck second line"
    with pytest.raises(BenchError, match="'misfit' raised SystemExit: 3"):
        misfit.correct(views[1])
    tuples = misfit.correct(views[2])  # the answer check refuses them, as it would in-process
    with pytest.raises(BenchError, match=r"decision 0 \(\w+\): pose: \(0, 0, 0, 0\) is not a Pose"):
        check_answer(tuples, views[2].shape, views[2].parts, misfit.name)
    # the child still serves, and it saw exactly what the harness holds
    view = dataclasses.replace(views[2], step=3)
    assert misfit.correct(view) == to_plain([("correct", p.pose) for p in view.parts])
    for view in views:
        view = dataclasses.replace(view, step=4)
        with pytest.raises(BenchError, match="ECHO") as err:
            misfit.correct(view)
        assert json.loads(str(err.value).split("ECHO ", 1)[1]) == cheaters.view_digest(view)
    assert misfit.needs == frozenset({"assembly_image"})


def test_crashes_and_hangs_are_bench_errors():
    views, _ = step_views(frozenset())
    slow = dict(step=0, seed=30)
    crash0, crash1, crash2, sleeper = start_all(
        (("cheaters:Crasher", SIZE), {}),
        (("cheaters:Crasher", SIZE), {}),
        (("cheaters:Crasher", SIZE), {}),
        (("cheaters:Sleeper", SIZE), {"timeout_s": 1.0}),
    )
    with pytest.raises(
        BenchError, match="stopped correcting step 0: its process exited with status 7"
    ):
        crash0.correct(views[0])
    with pytest.raises(BenchError, match=r"killed by signal 9 \(SIGKILL\)"):
        crash1.correct(views[1])
    with pytest.raises(BenchError, match=r"killed by signal 11 \(SIGSEGV\)"):
        crash2.correct(views[2])
    t0 = time.perf_counter()
    with pytest.raises(BenchError, match="no answer within 1 s"):
        sleeper.correct(dataclasses.replace(views[0], **slow))
    # killed at once: a child busy past its timeout never reads "close", so no 10 s grace
    assert time.perf_counter() - t0 < 8
    with pytest.raises(BenchError, match="closed"):
        sleeper.correct(views[0])
    for c in (crash0, crash1, crash2, sleeper):
        c.close()


def test_unknown_specs_are_one_line_errors():
    with pytest.raises(BenchError) as err:
        SandboxedCorrector("no-such-corrector", SIZE)
    assert "unknown corrector 'no-such-corrector'" in str(err.value)
    assert "\n" not in str(err.value)
    with pytest.raises(BenchError, match="cannot import 'no_such_module_xyz'"):
        SandboxedCorrector("no_such_module_xyz:Thing", SIZE)


def test_the_environment_is_scrubbed(monkeypatch, tmp_path):
    monkeypatch.setenv("BENCH_SECRET", "x")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")
    monkeypatch.setenv("LEGOECA_DATA", str(tmp_path / "data"))
    env = child_environment([str(tmp_path / "data")])
    assert "BENCH_SECRET" not in env and "LEGOECA_DATA" not in env
    assert env["PYOPENGL_PLATFORM"] == "osmesa"
    assert np.all([k in os.environ for k in env])


def test_a_tampered_yaw_from_the_child_is_refused_not_folded():
    """Pose() folds yaw modulo 4; a plain answer from the child must not be folded."""
    from benchmark.answers import PlainAnswer
    from legoeca.assemblers.base import StepPart

    def check(fields):
        plain = PlainAnswer.from_wire(([("correct", fields)], ""))
        return check_answer(plain, Assembly(default_catalog()), (StepPart("3001", 4),), "c")

    assert check((1.5, 2, 0.0, 3))[1] == (Pose(1.5, 2, 0.0, 3),)
    with pytest.raises(BenchError, match="decision 0 \\(3001\\): pose: yaw 4 is not an int 0-3"):
        check((1.5, 2, 0.0, 4))
    with pytest.raises(BenchError, match="pose: x 1 is not a multiple"):  # an int, not a float
        check((1, 2, 0.0, 3))

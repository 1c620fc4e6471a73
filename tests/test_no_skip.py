"""The suite's own rule (tests/conftest.py): with LEGOECA_NO_SKIP=1, as .ci/run sets it, a
skipped test fails naming its reason; without it, a skip stays a skip and says why."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

SKIPS = """
import pytest

@pytest.mark.skipif(True, reason="the marker's reason")
def test_marked():
    pass

def test_inside():
    pytest.skip("the call's reason")

@pytest.mark.xfail(reason="known", strict=True)
def test_expected_failure():
    assert False
"""
MODULE_SKIP = 'import pytest\npytest.importorskip("no_such_module_here")\n'


def _pytest(folder: Path, no_skip: bool, *files: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "LEGOECA_NO_SKIP"}
    if no_skip:
        env["LEGOECA_NO_SKIP"] = "1"
    args = [sys.executable, "-m", "pytest", "-q", "-rfEs", "-p", "no:cacheprovider", *files]
    return subprocess.run(args, cwd=folder, env=env, capture_output=True, text=True, timeout=120)


def _suite(tmp_path: Path) -> Path:
    shutil.copyfile(HERE / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_skips.py").write_text(SKIPS)
    (tmp_path / "test_module_skip.py").write_text(MODULE_SKIP)
    return tmp_path


def _must_run(where: str) -> str:
    return f"{where} skipped, but LEGOECA_NO_SKIP=1 says it must run: "


def test_skips_say_why_and_pass_without_the_variable(tmp_path):
    done = _pytest(_suite(tmp_path), False, "test_skips.py", "test_module_skip.py")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "3 skipped, 1 xfailed" in done.stdout
    for reason in ("the marker's reason", "the call's reason", "no_such_module_here"):
        assert reason in done.stdout


def test_with_the_variable_every_skip_fails_naming_its_reason(tmp_path):
    done = _pytest(_suite(tmp_path), True, "test_skips.py")
    assert done.returncode == 1, done.stdout + done.stderr
    # a skipif marker skips in the setup (an error), pytest.skip in the call (a failure); an
    # expected failure is no skip
    assert "1 failed, 1 xfailed, 1 error" in done.stdout
    assert _must_run("test_skips.py::test_marked") + "the marker's reason" in done.stdout
    assert _must_run("test_skips.py::test_inside") + "the call's reason" in done.stdout


def test_with_the_variable_a_module_that_skips_stops_the_collection(tmp_path):
    done = _pytest(_suite(tmp_path), True, "test_module_skip.py")
    assert done.returncode == 2, done.stdout + done.stderr  # interrupted: a collection error
    assert _must_run("test_module_skip.py") in done.stdout and "no_such_module_here" in done.stdout

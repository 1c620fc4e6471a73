"""The sealed corrector is held to a memory and a CPU-time limit (docs/reference/seal.md, "Limits"):
past one, the run stops with one line naming the corrector and the limit, the harness lives
on, the outputs written so far stay, and the same machine runs the next corrector."""

from __future__ import annotations

import resource
from pathlib import Path

import pytest
from click.testing import CliRunner

from benchmark.cli import main
from benchmark.errors import BenchError
from benchmark.sandbox import SandboxedCorrector

HERE = Path(__file__).parent
TINY = ["--manuals", "1", "--min-steps", "1", "--max-steps", "1", "--image-size", "64"]
TINY += ["--points-per-part", "5", "--pictures", "0", "--no-progress"]


@pytest.fixture(scope="module")
def view():
    from test_sandbox import step_views

    return step_views(frozenset())[0][0]


@pytest.mark.slow
def test_unbounded_allocation_stops_at_the_memory_limit(view):
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    grabber = SandboxedCorrector("hogs:Grabber", 64, memory_gib=1.0)
    with pytest.raises(BenchError, match=r"'hogs:Grabber' went past its memory limit of 1 GiB"):
        grabber.correct(view)
    grabber.close()
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    assert max(before, peak_kib) < 2 * 2**20  # no child ever held 2 GiB: the limit held
    # the harness goes on: a fresh corrector answers on the same machine
    with SandboxedCorrector("identity", 64) as identity:
        assert len(identity.correct(view).decisions) == len(view.parts)


def test_a_spinning_corrector_stops_at_the_cpu_limit(view):
    spinner = SandboxedCorrector("hogs:Spinner", 64, cpu_s=1.0, timeout_s=120)
    with pytest.raises(
        BenchError, match=r"'hogs:Spinner' went past its CPU-time limit of 1 s correcting step 0"
    ):
        spinner.correct(view)
    with pytest.raises(BenchError, match="closed"):
        spinner.correct(view)


def test_the_run_stops_in_one_line_and_keeps_its_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "earlier.txt").write_text("kept")
    res = CliRunner().invoke(
        main, ["run", "hogs:Spinner", "--cpu-limit", "1", "--out", str(out), *TINY]
    )
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert lines[-1].startswith("Error: corrector 'hogs:Spinner' went past its CPU-time limit")
    assert "Traceback" not in res.output
    assert (out / "earlier.txt").read_text() == "kept"


def test_a_crash_names_the_memory_limit_as_a_likely_cause():
    """C code that finds no memory often segfaults instead of raising: the line says so."""
    from test_sandbox import step_views

    view = step_views(frozenset())[0][2]  # step 2: the Crasher segfaults
    crasher = SandboxedCorrector("cheaters:Crasher", 64, memory_gib=3.0)
    with pytest.raises(BenchError, match=r"SIGSEGV\) \(if it ran out of its memory limit of 3 GiB"):
        crasher.correct(view)


def test_the_sealed_tmpfs_folders_hold_at_most_the_memory_limit(view):
    """Memory held as files in /dev/shm or the working folder (tmpfs) is bounded too."""
    filler = SandboxedCorrector("hogs:ShmFiller", 64, memory_gib=0.5)
    if filler.sandbox != "namespaces":
        filler.close()
        pytest.skip("no namespaces here: /dev/shm is the machine's")
    with pytest.raises(BenchError, match=r"raised RuntimeError: full after (\d+) MiB") as err:
        filler.correct(view)
    filler.close()
    assert int(err.value.args[0].split("full after ")[1].split()[0]) <= 512

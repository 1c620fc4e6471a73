"""Shared test fixtures: the tiny datasets that several test files read, generated once per
session, and the rule that turns a skip into a failure where every test must run (CI)."""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

import pytest

# Set by .ci/run: CI installs everything the suite needs (Mesa, chromium, SLURM, munge, the
# extras), so a test that skips there has lost its coverage silently.
NO_SKIP = "LEGOECA_NO_SKIP"


def _tree_digest(folder: Path) -> str:
    """One sha256 over every file's relative path and bytes under `folder`."""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def _halves_dataset(out: Path, *, steps: int, image_size: int, **config) -> Path:
    from legoeca.genconfig import GenerateConfig
    from legoeca.generate import run_generate
    from legoeca.manual import ManualConfig

    manual = ManualConfig(image_size=image_size, min_steps=steps, max_steps=steps, mean_steps=steps)
    config = GenerateConfig(shard_size=2, splits=(0.5, 0.5, 0.0), manual=manual, **config)
    run_generate(config, out, progress=False, log=lambda _: None)
    return out


@pytest.fixture(scope="session")
def halves_dataset():
    """``halves_dataset(out, steps=, image_size=, **config)``: generate into ``out``, with no
    output, manuals of exactly ``steps`` steps, half in train and half in val, two a shard,
    and the rest of ``GenerateConfig`` from ``config``; give ``out`` (a module's own tiny
    dataset, where the shared ones below do not fit)."""
    return _halves_dataset


@contextlib.contextmanager
def _shared_run(tmp_path_factory, name: str, **kw):
    """Generate `test_generate.tiny(**kw)` into a fresh folder; give (folder, summary), then
    check that no test wrote into it (a test that changes a dataset copies it first)."""
    from test_generate import tiny

    from legoeca.generate import run_generate

    out = tmp_path_factory.mktemp(name)
    summary = run_generate(tiny(**kw), out, progress=False, log=lambda _: None)
    before = _tree_digest(out)
    yield out, summary
    assert _tree_digest(out) == before, f"a test wrote into the shared dataset {name}: copy it"


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """`tiny()` of test_generate (3 manuals of 3-4 steps, one per shard, seed 11, the random
    test assembler): (folder, GenerateSummary). Read-only; copy the folder to change it."""
    with _shared_run(tmp_path_factory, "tiny-run") as run:
        yield run


@pytest.fixture(scope="session")
def tiny_dataset_4x2(tmp_path_factory):
    """`tiny(manuals=4, shard_size=2)`: two shards of two manuals each, for the card and the
    statistics. Read-only; copy it to change it."""
    with _shared_run(tmp_path_factory, "tiny-4x2", manuals=4, shard_size=2) as (out, _):
        yield out


def pytest_sessionstart(session):
    """Choose the GL backend once, here, as the CLIs do in their parent process: every process
    a test starts (workers, sealed correctors, CLI runs) inherits PYOPENGL_PLATFORM instead of
    probing both backends itself (about 2 s each). Tests of the probing set their own."""
    from legoeca.render.backend import select_backend

    with contextlib.suppress(RuntimeError):  # no backend: the render tests say so themselves
        select_backend()


def _skip_reason(report) -> str:
    longrepr = report.longrepr
    text = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    return text.removeprefix("Skipped: ")


def _fail_the_skip(report, where: str) -> None:
    if report.skipped and not hasattr(report, "wasxfail") and os.environ.get(NO_SKIP) == "1":
        report.outcome = "failed"
        reason = _skip_reason(report)
        report.longrepr = f"{where} skipped, but {NO_SKIP}=1 says it must run: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_the_skip(outcome.get_result(), item.nodeid)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_the_skip(outcome.get_result(), collector.nodeid)  # a module-level importorskip

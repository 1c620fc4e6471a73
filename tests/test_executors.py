"""Executors on a real Dask cluster on loopback: the same bytes as a local run, retries of a
failed task, a killed worker, a worker that cannot write, the benchmark, and a missing extra.

Faults are injected by test-only wrappers of `make_shard` (installed with monkeypatch; the
workers import them from this module) that consume a marker file on their first call."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from test_generate import digests, tiny

from legoeca import executors, generate
from legoeca.errors import UserError
from legoeca.executors import ExecutorConfig, TaskFailed, open_executor
from legoeca.generate import make_shard, run_generate
from legoeca.shards import validate

distributed = pytest.importorskip("distributed")


def quiet(_: str) -> None:
    pass


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    run_generate(tiny(manuals=2), out, progress=False, log=quiet)
    return out


@pytest.fixture(scope="module")
def scheduler():
    """A LocalCluster of 2 single-threaded worker processes that reschedules a task whose
    worker died once (allowed-failures 1); its address."""
    import dask

    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 1}),
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            memory_limit=0,
            dashboard_address=None,
            silence_logs=50,
        ) as cluster,
    ):
        yield cluster.scheduler_address


def on_cluster(address: str, retries: int = 2) -> ExecutorConfig:
    return ExecutorConfig("dask", workers=2, scheduler=address, retries=retries)


def _marker(out_dir: Path, fault: str, shard: int) -> Path:
    return out_dir.parent / "faults" / f"{fault}-{shard}"


def plant(out_dir: Path, fault: str, shard: int) -> Path:
    path = _marker(out_dir, fault, shard)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("")
    return path


def _consume(out_dir: Path, fault: str, shard: int) -> bool:
    """True once per planted marker (os.unlink succeeds for one caller only)."""
    try:
        os.unlink(_marker(out_dir, fault, shard))
    except FileNotFoundError:
        return False
    return True


def fail_once(config, shard, out_dir, progress=None):
    """make_shard that raises on its first call for a planted shard."""
    if _consume(out_dir, "fail", shard):
        raise RuntimeError(f"injected failure of shard {shard}")
    return make_shard(config, shard, out_dir, progress)


def die_once(config, shard, out_dir, progress=None):
    """make_shard whose worker process dies half-way through writing a planted shard (or on
    every call while the marker `die-always-N` exists)."""
    always = _marker(out_dir, "die-always", shard).exists()
    if always or _consume(out_dir, "die", shard):
        tmp = out_dir / f"shard-{shard:05d}.h5.tmp"
        tmp.write_bytes(b"half a shard")
        os._exit(1)
    return make_shard(config, shard, out_dir, progress)


def same_bytes(a: Path, b: Path) -> None:
    assert digests(a) == digests(b)
    for name in digests(a):
        assert (a / name).read_bytes() == (b / name).read_bytes()


def report_load(i: int) -> int:
    """A task that says how many tasks the scheduler has handed to workers right now."""
    from distributed import get_client

    busy = sum(len(keys) for keys in get_client().processing().values())
    time.sleep(0.2)
    return busy


@pytest.mark.slow
def test_no_more_tasks_in_flight_than_worker_threads(scheduler):
    """A free worker takes the next task: the scheduler never holds more than one per thread
    (dealt out up front, 8 tasks would put 2 on each of the 2 workers)."""
    with open_executor(on_cluster(scheduler)) as pool:
        tasks = [(i,) for i in range(8)]
        seen = dict(pool.map_unordered(report_load, tasks, [f"task {i}" for i in range(8)]))
    assert sorted(seen) == list(range(8))
    assert 1 <= max(seen.values()) <= 2


# ---------------------------------------------------------------------- generation
@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_bytes(reference, tmp_path, capsys):
    pool = ExecutorConfig("dask-local", workers=2)
    summary = run_generate(tiny(manuals=2), tmp_path, progress=True, log=quiet, executor=pool)
    same_bytes(tmp_path, reference)
    ref = json.loads((reference / "manifest.json").read_text())
    assert json.loads((tmp_path / "manifest.json").read_text()) == ref
    assert summary.made == [0, 1] and summary.manuals == 2
    assert "2/2" in capsys.readouterr().err  # the bar was fed through the distributed queue


@pytest.mark.slow
def test_a_task_that_fails_once_is_retried(reference, scheduler, tmp_path, monkeypatch):
    out = tmp_path / "out"
    marker = plant(out, "fail", 1)
    monkeypatch.setattr(generate, "make_shard", fail_once)
    logs: list[str] = []
    run_generate(
        tiny(manuals=2), out, progress=False, log=logs.append, executor=on_cluster(scheduler)
    )
    assert not marker.exists()  # the failure did happen
    assert any("shard 1" in m and "injected failure" in m and "retrying" in m for m in logs)
    same_bytes(out, reference)


@pytest.mark.slow
def test_failures_past_the_retries_stop_the_run_naming_the_shard(scheduler, tmp_path, monkeypatch):
    out = tmp_path / "out"
    monkeypatch.setattr(generate, "make_shard", fail_once)
    plant(out, "fail", 0)
    with pytest.raises(TaskFailed, match=r"shard 0 .* failed: 1 attempts.*injected failure"):
        run_generate(
            tiny(manuals=2), out, progress=False, log=quiet, executor=on_cluster(scheduler, 0)
        )


@pytest.mark.slow
def test_a_killed_worker_is_rescheduled_and_the_run_matches(
    reference, scheduler, tmp_path, monkeypatch
):
    out = tmp_path / "out"
    marker = plant(out, "die", 0)
    monkeypatch.setattr(generate, "make_shard", die_once)
    run_generate(tiny(manuals=2), out, progress=False, log=quiet, executor=on_cluster(scheduler))
    assert not marker.exists()
    same_bytes(out, reference)
    assert not list(out.glob("*.tmp"))


@pytest.mark.slow
def test_a_worker_dying_every_time_stops_the_run_and_a_rerun_completes_it(
    reference, scheduler, tmp_path, monkeypatch
):
    out = tmp_path / "out"
    plant(out, "die-always", 1)
    monkeypatch.setattr(generate, "make_shard", die_once)
    with pytest.raises(TaskFailed, match=r"shard 1 .* failed: its worker died on every try"):
        run_generate(
            tiny(manuals=2), out, progress=False, log=quiet, executor=on_cluster(scheduler)
        )
    with pytest.raises(UserError, match="incomplete run"):
        validate(out)  # what is there is intact: shard 0 at most, and no damaged shard 1
    assert not (out / "shard-00001.h5").exists()
    monkeypatch.undo()
    logs: list[str] = []
    run_generate(tiny(manuals=2), out, progress=False, log=logs.append)
    assert "resuming" in logs[0]
    same_bytes(out, reference)
    validate(out)


@pytest.mark.slow
def test_a_worker_that_cannot_write_gives_one_error(scheduler, tmp_path):
    (tmp_path / "shard-00000.h5").mkdir()  # the worker's rename onto it fails, every time
    with pytest.raises(TaskFailed, match=r"shard 0 .* failed: 2 attempts.*on worker tcp://"):
        run_generate(
            tiny(manuals=2), tmp_path, progress=False, log=quiet, executor=on_cluster(scheduler, 1)
        )


def test_a_worker_that_does_not_see_the_folder_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="cannot see .*manifest.json.*shared by every worker"):
        generate._shard_task(make_shard, tiny(), 0, tmp_path, None)


# ---------------------------------------------------------------------- benchmark
BENCH = ["--manuals", "2", "--min-steps", "3", "--max-steps", "3", "--image-size", "64"]
BENCH += ["--points-per-part", "20", "--pictures", "0", "--no-progress", "--seed", "1"]
BENCH += ["--workers", "2"]


@pytest.mark.slow
def test_benchmark_on_a_cluster_equals_the_local_benchmark(scheduler, tmp_path):
    from benchmark.cli import main

    runner = CliRunner()
    local, dask = tmp_path / "local", tmp_path / "dask"
    r = runner.invoke(main, ["run", "random", "--out", str(local), *BENCH])
    assert r.exit_code == 0, r.output
    r = runner.invoke(
        main,
        ["run", "random", "--out", str(dask), *BENCH, "--executor", "dask"]
        + ["--scheduler", scheduler],
    )
    assert r.exit_code == 0, r.output
    same_results(local, dask)


def same_results(a: Path, b: Path) -> None:
    """Two benchmark output folders hold the same results: results.json and per_part.csv byte
    for byte, per_manual.csv but for the one column that measures the run."""
    for name in ("results.json", "per_part.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    timing = ["cpu_seconds"]
    pd.testing.assert_frame_equal(
        pd.read_csv(a / "per_manual.csv").drop(columns=timing),
        pd.read_csv(b / "per_manual.csv").drop(columns=timing),
    )


# ---------------------------------------------------------------------- options, extras
def test_missing_dask_is_a_one_line_error_naming_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(UserError, match=r"pip install 'legoeca\[dask\]'"):
        with open_executor(ExecutorConfig("dask-local", workers=2)):
            pass
    from legoeca.cli import main

    args = ["generate", "--manuals", "1", "--out", str(tmp_path), "--executor", "dask-local"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2
    assert r.output.strip().splitlines()[-1].startswith("Error: the Dask executors need")


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"kind": "spark"}, "--executor 'spark'"),
        ({"kind": "dask"}, "needs --scheduler"),
        ({"kind": "local", "scheduler": "tcp://h:1"}, "--scheduler applies"),
        ({"retries": -1}, "--retries"),
    ],
)
def test_bad_executor_options_are_user_errors(kw, match):
    with pytest.raises(UserError, match=match):
        ExecutorConfig(**kw)


def test_an_unreachable_scheduler_is_a_user_error(monkeypatch, tmp_path):
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(UserError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
        with open_executor(ExecutorConfig("dask", scheduler="tcp://127.0.0.1:9")):
            pass
    with pytest.raises(UserError, match="not an address"):
        with open_executor(ExecutorConfig("dask", scheduler=str(tmp_path / "nope.json"))):
            pass


def test_shard_slice_options_are_checked(tmp_path):
    with pytest.raises(UserError, match="--shard-index 2 --shard-count 2"):
        run_generate(tiny(), tmp_path, progress=False, shard_index=2, shard_count=2)
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_dask_local_workers_run_without_profiler_and_trimmed_malloc():
    """The two Dask worker defaults that slowed tasks (docs/guide/cluster.md, "Dask worker
    settings"): the sampling
    profiler is off in a dask-local cluster, and a task undoes the nanny's
    MALLOC_TRIM_THRESHOLD_ (glibc)."""
    import dask

    def probe():
        return (
            dask.config.get("distributed.worker.profile.enabled"),
            "MALLOC_TRIM_THRESHOLD_" in os.environ,
            executors.restore_malloc_thresholds(),
        )

    with open_executor(ExecutorConfig("dask-local", workers=1)) as pool:
        (_, (profiling, trimmed, restored)), *_ = pool.client.run(probe).items()
    assert profiling is False
    assert trimmed and restored == sys.platform.startswith("linux")


def test_restore_malloc_thresholds_only_acts_when_the_variable_is_set(monkeypatch):
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    assert executors.restore_malloc_thresholds() is False
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    assert executors.restore_malloc_thresholds() is sys.platform.startswith("linux")


@pytest.mark.slow
def test_dask_local_retries_a_task_whose_worker_died_and_names_it(reference, tmp_path, monkeypatch):
    """dask-local's scheduler is this process's: a worker death comes back to the client,
    which logs it naming the shard and resubmits it."""
    out = tmp_path / "out"
    plant(out, "die", 1)
    monkeypatch.setattr(generate, "make_shard", die_once)
    logs: list[str] = []
    pool = ExecutorConfig("dask-local", workers=2)
    run_generate(tiny(manuals=2), out, progress=False, log=logs.append, executor=pool)
    retried = [m for m in logs if "retrying" in m]
    assert len(retried) == 1 and retried[0].startswith("shard 1 (shard-00001.h5): attempt 1")
    assert "because its worker tcp://" in retried[0] and "died" in retried[0]
    same_bytes(out, reference)


def test_slurm_settings_come_from_dask_jobqueue_config_with_our_defaults(monkeypatch):
    import dask

    from legoeca import slurm

    opts = slurm.cluster_options(dask.config)
    assert (opts["cores"], opts["processes"], opts["memory"]) == (1, 1, slurm.DEFAULT_MEMORY)
    assert opts["scheduler_options"] == {"dashboard_address": None}
    assert opts["job_script_prologue"] == slurm.PROLOGUE
    settings = {
        "jobqueue.slurm.memory": "16GB",
        "jobqueue.slurm.scheduler-options": {"host": "127.0.0.1"},
        "jobqueue.slurm.job-script-prologue": ["module load mesa"],
    }
    with dask.config.set(settings):
        opts = slurm.cluster_options(dask.config)
    assert opts["memory"] == "16GB"
    assert opts["scheduler_options"] == {"dashboard_address": None, "host": "127.0.0.1"}
    assert opts["job_script_prologue"] == ["module load mesa", *slurm.PROLOGUE]


def test_slurm_without_its_extra_or_sbatch_is_one_line(monkeypatch):
    from legoeca import slurm

    monkeypatch.setitem(sys.modules, "dask_jobqueue", None)
    with pytest.raises(UserError, match=r"needs the 'slurm' extra: pip install 'legoeca\[slurm\]'"):
        slurm.require_jobqueue()
    monkeypatch.undo()
    pytest.importorskip("dask_jobqueue")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(UserError, match="sbatch is not on PATH"):
        slurm.require_jobqueue()

"""A real single-node SLURM on loopback (scripts/cluster-up.sh, stopped by cluster-down.sh):
a job array plus merge, `--executor slurm` (dask-jobqueue), a worker job cancelled mid-run, a
job that fails on every try, a refused job script, and the benchmark.

Faults are injected by test-only wrappers of `make_shard` that the worker jobs import from this
module (PYTHONPATH, which sbatch passes on): they cancel their own SLURM job with scancel."""

from __future__ import annotations

import importlib.util
import json
import os
import shlex
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_executors import BENCH, fail_once, same_bytes, same_results
from test_executors import plant as plant_failure
from test_generate import digests, tiny
from test_merge import MANUALS, cli_args

from legoeca import generate
from legoeca.errors import UserError
from legoeca.executors import ExecutorConfig, TaskFailed
from legoeca.generate import make_shard, run_generate
from legoeca.shards import validate

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DAEMONS = ("munged", "mungekey", "slurmctld", "slurmd", "sbatch")
missing = [d for d in DAEMONS if shutil.which(d) is None]
# each test says why it skips (-rs); .ci/run turns these skips into failures (conftest.py)
pytestmark = [
    pytest.mark.skipif(
        bool(missing),
        reason=f"SLURM/munge not installed (no {', '.join(missing)} on PATH): `make "
        "cluster-deps` installs Debian's slurmctld slurmd slurm-client munge "
        "(docs/guide/cluster.md)",
    ),
    pytest.mark.skipif(
        importlib.util.find_spec("dask_jobqueue") is None,
        reason="dask-jobqueue is not installed: pip install 'legoeca[slurm]'",
    ),
]


def quiet(_: str) -> None:
    pass


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A SLURM of the project's own scripts, in a state folder of its own, on free ports; the
    environment that sbatch and the worker jobs need. Always stopped, even when a test fails."""
    state = tmp_path_factory.mktemp("cluster")
    env = dict(
        os.environ,
        CLUSTER_DIR=str(state),
        SLURMCTLD_PORT=str(free_port()),
        SLURMD_PORT=str(free_port()),
    )
    up = subprocess.run(
        [ROOT / "scripts" / "cluster-up.sh"], env=env, capture_output=True, text=True
    )
    try:
        assert up.returncode == 0, up.stderr + up.stdout
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("SLURM_CONF", str(state / "slurm.conf"))
            # the worker jobs import this module's fault wrappers and the test assembler
            mp.setenv("PYTHONPATH", os.pathsep.join([str(HERE), *sys.path]))
            import dask

            logs = state / "jobs"
            with dask.config.set(
                {
                    "jobqueue.slurm.scheduler-options": {"host": "127.0.0.1"},
                    "jobqueue.slurm.log-directory": str(logs),
                    "jobqueue.slurm.memory": "1GB",
                }
            ):
                yield state
    finally:
        pids = [int(p.read_text()) for p in (state / "pids").glob("*.pid")]
        down = subprocess.run(
            [ROOT / "scripts" / "cluster-down.sh"], env=env, capture_output=True, text=True
        )
        assert down.returncode == 0, down.stderr
        assert not (state / "pids").exists()
        assert not [p for p in pids if running(p)], "cluster-down left a daemon running"


def running(pid: int) -> bool:
    """True if `pid` is a live process (a zombie is not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


@pytest.fixture(scope="module")
def reference(tiny_run):
    """`tiny()` (MANUALS manuals) generated once per session (conftest.py), read-only."""
    return tiny_run[0]


def on_slurm(retries: int = 2) -> ExecutorConfig:
    return ExecutorConfig("slurm", workers=2, retries=retries)


# ---------------------------------------------------------------------- faults
def _marker(out_dir: Path, shard: int, always: bool = False) -> Path:
    return out_dir.parent / "faults" / f"{'always' if always else 'once'}-{shard}"


def plant(out_dir: Path, shard: int, always: bool = False) -> Path:
    path = _marker(out_dir, shard, always)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("")
    return path


def cancel_own_job(config, shard, out_dir, progress=None):
    """make_shard whose SLURM job is cancelled (scancel) half-way through a planted shard:
    once per `once-N` marker, or every time while `always-N` exists."""
    once = _marker(out_dir, shard)
    hit = _marker(out_dir, shard, always=True).exists()
    if not hit:
        try:
            os.unlink(once)
            hit = True
        except FileNotFoundError:
            pass
    if hit:
        (out_dir / f"shard-{shard:05d}.h5.tmp").write_bytes(b"half a shard")
        subprocess.run(["scancel", os.environ["SLURM_JOB_ID"]], check=True)
        time.sleep(120)  # the job's end kills this process
    return make_shard(config, shard, out_dir, progress)


# ---------------------------------------------------------------------- job array + merge
def test_a_job_array_plus_merge_is_one_run(cluster, reference, tmp_path):
    """sbatch --array=0-1 of `legoeca generate --shard-index $SLURM_ARRAY_TASK_ID
    --shard-count 2` (job 0 makes shards 0 and 2, job 1 shard 1; both at once on the 2 CPUs),
    then `legoeca merge`: the bytes of one local run."""
    parts = tmp_path / "parts"
    job = cli_args(Path("PART"), "--shard-count", "2")
    # the shell expands $SLURM_ARRAY_TASK_ID in the part folder
    part = f'"{parts}/part-$SLURM_ARRAY_TASK_ID"'
    command = " ".join(part if a == "PART" else shlex.quote(a) for a in job)
    script = tmp_path / "array.sh"
    script.write_text(
        "#!/bin/sh\n"
        f"#SBATCH --array=0-1 --cpus-per-task=1 --output={tmp_path}/array-%a.out\n"
        f"{command} --shard-index $SLURM_ARRAY_TASK_ID\n"
    )
    done = subprocess.run(
        ["sbatch", "--wait", str(script)], capture_output=True, text=True, timeout=300
    )
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("array-*.out")))
    assert done.returncode == 0, done.stderr + logs
    assert sorted(p.name for p in parts.iterdir()) == ["part-0", "part-1"]
    assert sorted(digests(parts / "part-0")) == ["shard-00000.h5", "shard-00002.h5"]
    merged = tmp_path / "merged"
    from legoeca.cli import main

    r = CliRunner().invoke(main, ["merge", str(merged), *map(str, sorted(parts.iterdir()))])
    assert r.exit_code == 0, r.output
    assert (merged / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    same_bytes(merged, reference)
    validate(merged)


# ---------------------------------------------------------------------- --executor slurm
def test_slurm_executor_gives_the_local_bytes(cluster, reference, tmp_path, capsys):
    summary = run_generate(
        tiny(manuals=MANUALS), tmp_path, progress=True, log=quiet, executor=on_slurm()
    )
    same_bytes(tmp_path, reference)
    ref = json.loads((reference / "manifest.json").read_text())
    got = json.loads((tmp_path / "manifest.json").read_text())
    ref["config"]["workers"] = got["config"]["workers"]  # a run-only setting
    assert got == ref
    assert summary.made == [0, 1, 2]
    assert f"{MANUALS}/{MANUALS}" in capsys.readouterr().err  # progress from the worker jobs


def test_a_worker_job_cancelled_mid_run_is_survived(cluster, reference, tmp_path, monkeypatch):
    out = tmp_path / "out"
    marker = plant(out, 1)
    monkeypatch.setattr(generate, "make_shard", cancel_own_job)
    logs: list[str] = []
    run_generate(tiny(manuals=MANUALS), out, progress=False, log=logs.append, executor=on_slurm())
    assert not marker.exists()  # the job was cancelled
    retried = [m for m in logs if "retrying" in m]
    assert len(retried) == 1, logs
    assert retried[0].startswith("shard 1 (shard-00001.h5): attempt 1 failed because its worker")
    assert "(SLURM job " in retried[0] and "died" in retried[0]
    same_bytes(out, reference)
    assert not list(out.glob("*.tmp"))


def test_a_job_that_fails_every_time_is_one_line_and_a_rerun_resumes(
    cluster, reference, tmp_path, monkeypatch
):
    from legoeca.cli import main

    out = tmp_path / "out"
    plant(out, 2, always=True)
    monkeypatch.setattr(generate, "make_shard", cancel_own_job)
    args = cli_args(out, "--executor", "slurm", "--workers", "2", "--retries", "1")[3:]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 1, r.output
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("Error: shard 2 (shard-00002.h5) failed: 2 attempts, the last because")
    assert "(SLURM job " in last and last.endswith("died")
    with pytest.raises(UserError, match="incomplete run"):
        validate(out)
    monkeypatch.undo()
    logs: list[str] = []
    run_generate(tiny(manuals=MANUALS), out, progress=False, log=logs.append, executor=on_slurm())
    assert "resuming" in logs[0]
    same_bytes(out, reference)
    assert sorted(digests(out)) == sorted(digests(reference))


def test_a_job_script_slurm_refuses_is_a_user_error(cluster, tmp_path):
    import dask

    with dask.config.set({"jobqueue.slurm.queue": "no-such-partition"}):
        with pytest.raises(
            UserError, match="sbatch --test-only refuses the worker job script: .*partition"
        ):
            run_generate(tiny(manuals=1), tmp_path, progress=False, log=quiet, executor=on_slurm())


def test_failed_tasks_name_their_slurm_job(cluster, tmp_path, monkeypatch):
    out = tmp_path / "out"
    plant_failure(out, "fail", 0)
    monkeypatch.setattr(generate, "make_shard", fail_once)
    with pytest.raises(TaskFailed, match=r"shard 0 .* 1 attempts, the last on worker .*SLURM job"):
        run_generate(tiny(manuals=1), out, progress=False, log=quiet, executor=on_slurm(0))


# ---------------------------------------------------------------------- benchmark
def test_benchmark_on_slurm_equals_the_local_benchmark(cluster, tmp_path):
    from benchmark.cli import main

    runner = CliRunner()
    local, slurm = tmp_path / "local", tmp_path / "slurm"
    r = runner.invoke(main, ["run", "random", "--out", str(local), *BENCH])
    assert r.exit_code == 0, r.output
    r = runner.invoke(main, ["run", "random", "--out", str(slurm), *BENCH, "--executor", "slurm"])
    assert r.exit_code == 0, r.output
    same_results(local, slurm)

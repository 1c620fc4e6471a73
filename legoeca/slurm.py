"""`--executor slurm`: Dask workers submitted as SLURM jobs by dask-jobqueue's SLURMCluster.

The scheduler runs in this process; `--workers N` worker processes run in SLURM jobs (one
single-threaded process per job unless dask-jobqueue's own config says otherwise). Partition,
account, walltime, memory and the rest come from dask-jobqueue's configuration (its
``jobqueue.slurm`` section: a YAML file or ``DASK_JOBQUEUE__SLURM__*`` variables), with the
defaults below where it leaves them unset. The job script is checked by ``sbatch --test-only``
before anything is submitted, so a bad directive is one line at once; and the cluster is kept at
N jobs while the run goes on, so a job that dies (scancel, a node lost, walltime) is replaced
(docs/guide/cluster.md). dask-jobqueue is the ``slurm`` extra, imported only here.
"""

from __future__ import annotations

import contextlib
import importlib
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from .errors import UserError

# used where dask-jobqueue's config leaves a value unset (its defaults are null for these)
DEFAULT_CORES = 1
DEFAULT_MEMORY = "4GB"
# how often the job count is restored after a worker job ended, in milliseconds
KEEP_EVERY_MS = 1000
# how long a vanished worker job is waited for before it counts as gone (Dask's default: 15 s)
LOST_JOB_S = "3s"
# what every worker job exports: the sampling profiler off (docs/guide/cluster.md, "Dask worker
# settings")
PROLOGUE = ["export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False"]


def require_jobqueue() -> Any:
    """The `dask_jobqueue` module, or a UserError naming the extra and what else is missing."""
    try:
        module = importlib.import_module("dask_jobqueue")
    except ImportError:
        raise UserError(
            "--executor slurm needs the 'slurm' extra: pip install 'legoeca[slurm]'"
        ) from None
    if shutil.which("sbatch") is None:
        raise UserError("--executor slurm: sbatch is not on PATH (is this a SLURM login node?)")
    return module


def cluster_options(dask_config: Any) -> dict[str, Any]:
    """SLURMCluster's keyword arguments: dask-jobqueue's config, our defaults where it is unset."""

    def get(key: str) -> Any:
        return dask_config.get(key, None)

    return {
        "cores": get("jobqueue.slurm.cores") or DEFAULT_CORES,
        "processes": get("jobqueue.slurm.processes") or 1,
        "memory": get("jobqueue.slurm.memory") or DEFAULT_MEMORY,
        "job_script_prologue": [*(get("jobqueue.slurm.job-script-prologue") or []), *PROLOGUE],
        "scheduler_options": {
            "dashboard_address": None,
            **(get("jobqueue.slurm.scheduler-options") or {}),
        },
    }


def check_job_script(script: str) -> None:
    """`sbatch --test-only` on the worker job script: a UserError with sbatch's own words if
    SLURM would refuse it (an unknown partition, too much memory, a bad directive)."""
    done = subprocess.run(
        ["sbatch", "--test-only"], input=script, capture_output=True, text=True, timeout=60
    )
    if done.returncode != 0:
        said = " ".join(done.stderr.split()) or f"exit status {done.returncode}"
        raise UserError(
            f"--executor slurm: sbatch --test-only refuses the worker job script: {said}"
        )


@dataclass
class SlurmJobs:
    """The worker jobs of one SLURMCluster: which SLURM job a worker (by name) ran in."""

    cluster: Any
    seen: dict[str, str] = field(default_factory=dict)

    def note(self) -> None:
        """Remember each job's id (a dead job leaves the cluster's table after a while)."""
        for name, job in list(self.cluster.workers.items()):
            if getattr(job, "job_id", None):
                self.seen[str(name)] = str(job.job_id)

    def job_of(self, worker_name: Any) -> str | None:
        """The SLURM job id of the worker called `worker_name` (a name of a process in a job
        with several processes ends in -K)."""
        self.note()
        name = str(worker_name)
        return self.seen.get(name) or self.seen.get(name.rsplit("-", 1)[0])


@contextlib.contextmanager
def slurm_cluster(workers: int) -> Iterator[tuple[Any, SlurmJobs]]:
    """A SLURMCluster of `workers` worker processes, kept at that size; yields (cluster,
    jobs). Closing it cancels its jobs."""
    jobqueue = require_jobqueue()
    import dask
    from tornado.ioloop import PeriodicCallback

    with dask.config.set({"distributed.deploy.lost-worker-timeout": LOST_JOB_S}):
        cluster = jobqueue.SLURMCluster(**cluster_options(dask.config))
        try:
            check_job_script(cluster.job_script())
            cluster.scale(n=workers)
            jobs = SlurmJobs(cluster)

            def keep() -> None:
                jobs.note()
                cluster.scale(n=workers)  # submits a job for each one that is gone

            keeper = PeriodicCallback(keep, KEEP_EVERY_MS)
            cluster.loop.add_callback(keeper.start)
            try:
                yield cluster, jobs
            finally:
                cluster.loop.add_callback(keeper.stop)
        finally:
            cluster.close()

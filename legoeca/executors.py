"""Where the tasks of a run execute: local processes (loky) or a Dask cluster.

Both runners (`legoeca generate`, `legoeca-bench run`) hand a list of independent tasks to
`open_executor(...).map_unordered(fn, tasks, names)` and get `(task number, result)` pairs back
as tasks finish, in any order, so they can update their manifest and progress bar as results
arrive. Kinds (docs/guide/cluster.md):

- ``local``: loky worker processes on this machine (the default); a failure stops the run.
- ``dask``: an existing Dask cluster, ``--scheduler tcp://HOST:PORT`` (or a scheduler file).
- ``dask-local``: a Dask ``LocalCluster`` of ``--workers`` single-threaded processes.
- ``slurm``: ``--workers`` Dask worker processes in SLURM jobs (dask-jobqueue, legoeca.slurm).

On Dask, at most as many tasks as the cluster has worker threads are in flight at once, and each
finished task lets the next one in: a free worker takes the next task, as with loky, rather than
the scheduler dealing every task out at the start (shards differ in length, so dealing them out
leaves one worker idle at the end). A task that raises is resubmitted up to ``retries`` times. A
task whose worker process dies is, on a scheduler of this process (``dask-local``, ``slurm``),
resubmitted up to ``retries`` times as well, with a log line naming it; an external scheduler
reschedules it itself (its ``allowed-failures``). Past that the run stops with `TaskFailed`,
naming the task and the worker's error. Exceptions of the types the caller calls final (a
deterministic failure, a user mistake) stop the run at once, re-raised as they are.

Dask is an optional extra (``pip install legoeca[dask]``; ``legoeca[slurm]`` adds dask-jobqueue):
it is imported only here, only for the Dask kinds, and its absence is a one-line `UserError`
naming the extra.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import itertools
import logging
import multiprocessing
import os
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import UserError

__all__ = ["EXECUTORS", "ExecutorConfig", "TaskFailed", "open_executor"]

#: the executor kinds (`ExecutorConfig.kind`), described above
EXECUTORS = ("local", "dask", "dask-local", "slurm")
DEFAULT_RETRIES = 2
# how long a run waits for the first worker of an existing cluster before it gives up
WORKER_WAIT_S = 60.0
CONNECT_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class ExecutorConfig:
    """Which executor runs the tasks: kind, worker processes, scheduler, retries per task."""

    kind: str = "local"
    workers: int = 1
    scheduler: str | None = None  # tcp://HOST:PORT or a scheduler JSON file (kind "dask")
    retries: int = DEFAULT_RETRIES

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise UserError(f"--executor {self.kind!r}: use one of {', '.join(EXECUTORS)}")
        if self.workers < 1:
            raise UserError(f"--workers must be at least 1, got {self.workers}")
        if self.retries < 0:
            raise UserError(f"--retries must be non-negative, got {self.retries}")
        if self.kind == "dask" and not self.scheduler:
            raise UserError("--executor dask needs --scheduler tcp://HOST:PORT (or a file)")
        if self.kind != "dask" and self.scheduler:
            raise UserError(f"--scheduler applies to --executor dask, not {self.kind!r}")


class TaskFailed(RuntimeError):
    """A task failed on every attempt it was allowed: names the task and the last error."""

    def __init__(self, name: str, cause: str) -> None:
        super().__init__(name, cause)
        self.name, self.cause = name, cause

    def __str__(self) -> str:
        return f"{self.name} failed: {self.cause}"


class WorkerError(Exception):
    """An exception a task raised on a Dask worker, with the worker's address attached."""

    def __init__(self, worker: str, error: BaseException) -> None:
        super().__init__(worker, error)
        self.worker, self.error = worker, error

    def __str__(self) -> str:
        return f"on worker {self.worker}: {type(self.error).__name__}: {self.error}"


def require_dask() -> Any:
    """The `distributed` module, or a UserError naming the extra that provides it."""
    try:
        return importlib.import_module("distributed")
    except ImportError:
        raise UserError(
            "the Dask executors need the 'dask' extra: pip install 'legoeca[dask]'"
        ) from None


# ---------------------------------------------------------------------- local (loky)
class LocalExecutor:
    """loky processes on this machine; progress through a multiprocessing.Manager queue."""

    def __init__(self, config: ExecutorConfig) -> None:
        self.config = config
        self.workers = config.workers

    @contextlib.contextmanager
    def queue(self) -> Iterator[Any]:
        """A queue tasks may `put` into and this process `get`s from."""
        with multiprocessing.Manager() as mgr:
            yield mgr.Queue()

    def map_unordered(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[tuple],
        names: Sequence[str],
        final: tuple[type[BaseException], ...] = (),
        log: Callable[[str], None] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """Run `fn(*args)` for each task; yield (task number, result) as each finishes. Any
        exception stops the run and is raised as it is."""
        from joblib import Parallel, delayed

        if not tasks:
            return
        n_jobs = max(1, min(self.workers, len(tasks)))
        runner = Parallel(n_jobs=n_jobs, backend="loky", return_as="generator_unordered")
        yield from runner(delayed(_numbered)(i, fn, args) for i, args in enumerate(tasks))


def _numbered(i: int, fn: Callable[..., Any], args: tuple) -> tuple[int, Any]:
    return i, fn(*args)


# ---------------------------------------------------------------------- Dask
class DaskExecutor:
    """Tasks on a Dask cluster (client-side retries, unordered results, a distributed queue).

    `owned`: the scheduler is this process's (allowed-failures 0), so a task whose worker died
    comes back here and is retried like one that raised. `expected`: the worker threads the
    cluster will have (SLURM jobs may still be queued). `job_of`: a worker's SLURM job, by name.
    """

    def __init__(
        self,
        config: ExecutorConfig,
        client: Any,
        owned: bool = False,
        expected: int = 0,
        job_of: Callable[[Any], str | None] | None = None,
    ) -> None:
        self.config = config
        self.client = client
        self.owned, self.expected, self.job_of = owned, expected, job_of
        threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
        self.workers = max(1, expected or threads)

    def _slots(self) -> int:
        """How many tasks may be in flight: the cluster's worker threads now (workers may
        join or leave while a run goes on), or the threads it is expected to have, at least 1."""
        return max(1, self.expected, sum(self.client.nthreads().values()))

    def _died(self, error: Any) -> str:
        """What to say of a worker that died under a task (KilledWorker)."""
        worker = error.last_worker
        job = self.job_of(worker.name) if self.job_of is not None else None
        return f"its worker {worker.address}" + (f" (SLURM job {job})" if job else "") + " died"

    @contextlib.contextmanager
    def queue(self) -> Iterator[Any]:
        """A queue held by the scheduler: tasks on any machine `put` into it."""
        distributed = require_dask()
        yield distributed.Queue(f"legoeca-progress-{uuid.uuid4().hex}", client=self.client)

    def map_unordered(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[tuple],
        names: Sequence[str],
        final: tuple[type[BaseException], ...] = (),
        log: Callable[[str], None] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """Run `fn(*args)` for each task on the cluster; yield (task number, result) as each
        finishes. A task that raises is resubmitted up to `retries` times, unless its
        exception is one of `final` (raised as it is); past that, TaskFailed."""
        distributed = require_dask()
        token = uuid.uuid4().hex[:8]
        attempts = [0] * len(tasks)
        number: dict[str, int] = {}
        live: list[Any] = []

        def submit(i: int) -> Any:
            key = f"legoeca-{token}-{i}-try{attempts[i]}"
            attempts[i] += 1
            number[key] = i
            future = self.client.submit(_on_worker, fn, *tasks[i], key=key, pure=False)
            live.append(future)
            return future

        waiting = iter(range(len(tasks)))
        first = [submit(i) for i in itertools.islice(waiting, self._slots())]
        pending = distributed.as_completed(first)
        try:
            for future in pending:
                i = number[future.key]
                if future.status == "finished":
                    result = future.result()
                    future.release()
                    # one new task per finished one, so a free worker takes the next task
                    # (as loky does) instead of the scheduler splitting them all up front
                    for j in itertools.islice(waiting, max(0, self._slots() - pending.count())):
                        pending.add(submit(j))
                    yield i, result
                    continue
                error = future.exception()
                future.release()
                if isinstance(error, distributed.KilledWorker) and not self.owned:
                    # the scheduler already rescheduled it (allowed-failures) as workers died
                    raise TaskFailed(names[i], f"its worker died on every try: {error}")
                if isinstance(error, WorkerError) and isinstance(error.error, final):
                    raise error.error
                if isinstance(error, distributed.KilledWorker):
                    cause = f"because {self._died(error)}"
                elif isinstance(error, WorkerError):
                    cause = str(error)
                else:
                    cause = f"with {error!r}"
                if attempts[i] > self.config.retries:
                    raise TaskFailed(names[i], f"{attempts[i]} attempts, the last {cause}")
                if log is not None:
                    log(f"{names[i]}: attempt {attempts[i]} failed {cause}; retrying")
                pending.add(submit(i))
        finally:
            self.client.cancel([f for f in live if not f.done()])


# glibc's mallopt parameters, and the values its own dynamic rule settles at on 64-bit
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_MAX = 32 << 20
TRIM_THRESHOLD = 2 * MMAP_THRESHOLD_MAX


def restore_malloc_thresholds() -> bool:
    """Undo ``MALLOC_TRIM_THRESHOLD_`` in this process, if it is set (True if it was).

    Dask's nanny starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``. Setting it also
    turns off glibc's dynamic mmap threshold, so each array over 128 KiB is a fresh mmap whose
    pages fault in again and are unmapped when freed. A step allocates and frees arrays of
    1-12 MB by the hundred, and that made a task about 30 % slower
    (docs/notes/2026-12-cluster-executors.md). This sets
    both thresholds to the values glibc's dynamic rule reaches by itself."""
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc: the variable means nothing there
        return False
    mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX)
    mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    return True


def _on_worker(fn: Callable[..., Any], *args: Any) -> Any:
    """Run one task on a Dask worker; an exception comes back with the worker's address."""
    restore_malloc_thresholds()
    try:
        return fn(*args)
    except Exception as exc:
        from distributed import get_worker

        try:
            address = get_worker().address
        except ValueError:
            address = "?"
        if os.environ.get("SLURM_JOB_ID"):
            address += f" (SLURM job {os.environ['SLURM_JOB_ID']})"
        raise WorkerError(address, exc) from exc


def _connect(distributed: Any, scheduler: str) -> Any:
    """A client of the scheduler at `scheduler` (an address, or a scheduler JSON file)."""
    kwargs: dict[str, Any] = {"timeout": CONNECT_TIMEOUT_S}
    if "://" not in scheduler:
        path = Path(scheduler)
        if not path.is_file():
            raise UserError(f"--scheduler {scheduler}: not an address (tcp://…) nor a file")
        kwargs["scheduler_file"] = str(path)
    else:
        kwargs["address"] = scheduler
    try:
        client = distributed.Client(**kwargs)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        client.close()
        raise UserError(
            f"--scheduler {scheduler}: no worker connected within {WORKER_WAIT_S:.0f} s"
        ) from None
    return client


@contextlib.contextmanager
def open_executor(config: ExecutorConfig) -> Iterator[LocalExecutor | DaskExecutor]:
    """The executor `config` asks for, started here and shut down after (a LocalCluster's
    workers are started after the caller has set up the environment they inherit)."""
    if config.kind == "local":
        yield LocalExecutor(config)
        return
    distributed = require_dask()
    import dask

    if config.kind == "dask":
        client = _connect(distributed, str(config.scheduler))
        try:
            yield DaskExecutor(config, client)
        finally:
            client.close()
        return
    settings = {
        # a task whose worker died comes back to map_unordered, which retries and logs it
        "distributed.scheduler.allowed-failures": 0,
        # the workers' sampling profiler (every 10 ms) cost 16 % of a run
        # (docs/notes/2026-12-cluster-executors.md)
        "distributed.worker.profile.enabled": False,
    }
    if config.kind == "slurm":
        from .slurm import slurm_cluster

        with (
            dask.config.set(settings),
            slurm_cluster(config.workers) as (cluster, jobs),
            distributed.Client(cluster) as client,
        ):
            yield DaskExecutor(
                config, client, owned=True, expected=config.workers, job_of=jobs.job_of
            )
        return
    with (
        dask.config.set(settings),
        distributed.LocalCluster(
            n_workers=config.workers,
            threads_per_worker=1,
            processes=True,
            memory_limit=0,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield DaskExecutor(config, client, owned=True)

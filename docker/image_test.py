"""Run the worker image for real (`make image-test`; slow, so not part of the tests).

1. `legoeca doctor --check` in a container;
2. a `dask scheduler` on this machine (127.0.0.1) and a `dask worker` in a container
   (--network=host) that joins it, with the output folder mounted at the same path;
3. `legoeca generate --executor dask` through that worker, and the same run locally;
4. the two datasets compared byte for byte (manifest and every shard).

Each stage's duration is printed. Containers run detached and are polled with `inspect` (an
attached run waits ~20 s after its container exits under podman here); everything this starts
is stopped at the end, by container id and PID. ENGINE (e.g. "podman --runtime runc"),
RUN_FLAGS and IMAGE come from the Makefile.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

ENGINE = shlex.split(os.environ.get("ENGINE", "podman"))
RUN_FLAGS = shlex.split(os.environ.get("RUN_FLAGS", ""))
IMAGE = os.environ.get("IMAGE", "localhost/legoeca-worker:latest")
BIN = Path(sys.executable).parent
# small but real: the default assembler, 4 manuals in 4 shards, 2 worker processes
RUN = ["--manuals", "4", "--shard-size", "1", "--steps", "3-4", "--image-size", "128"]
RUN += ["--seed", "3", "--workers", "2", "--no-progress"]
UID = 1000  # the image's user


def engine(*args: str, check: bool = True) -> str:
    done = subprocess.run([*ENGINE, *args], capture_output=True, text=True)
    if check and done.returncode != 0:
        raise SystemExit(f"{' '.join([*ENGINE, *args])}: {done.stderr.strip()}")
    return done.stdout.strip()


def wait_exit(cid: str, timeout: float) -> int:
    """Poll the container until it has exited; its exit code."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status, code = engine("inspect", "-f", "{{.State.Status}} {{.State.ExitCode}}", cid).split()
        if status in ("exited", "stopped"):
            return int(code)
        time.sleep(0.2)
    raise SystemExit(f"container {cid[:12]} still runs after {timeout:.0f} s")


@contextlib.contextmanager
def container(*args: str) -> Iterator[str]:
    """A detached container of IMAGE running `args`; removed afterwards."""
    cid = engine("run", "-d", *RUN_FLAGS, *args)
    try:
        yield cid
    finally:
        engine("rm", "-f", "-t", "5", cid, check=False)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def workers_of(address: str) -> str:
    """Wait for the 2 worker processes at the scheduler; say where they run (the image's
    interpreter, not this machine's)."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=120)
        found = client.run(lambda: f"{sys.executable} (Python {sys.version.split()[0]})")
    places = sorted(set(found.values()))
    if len(places) != 1 or not places[0].startswith("/opt/venv/bin/python"):
        raise SystemExit(f"the workers at {address} are not the image's: {places}")
    return f"{len(found)} processes, {places[0]}"


def stage(name: str, t0: float) -> float:
    t = time.perf_counter()
    print(f"[{t - t0:7.1f} s] {name}", flush=True)
    return t


def same_dataset(a: Path, b: Path) -> list[str]:
    names = sorted(p.name for p in a.iterdir())
    if names != sorted(p.name for p in b.iterdir()):
        raise SystemExit(f"{a} and {b} hold different files")
    for name in names:
        if (a / name).read_bytes() != (b / name).read_bytes():
            raise SystemExit(f"{a / name} and {b / name} differ")
    return names


def main() -> None:
    print(f"image-test: {IMAGE} ({' '.join(ENGINE)})", flush=True)
    size = int(engine("image", "inspect", "-f", "{{.Size}}", IMAGE)) / 1e6
    print(f"image size: {size:.0f} MB")
    t = t0 = time.perf_counter()

    with container(IMAGE, "legoeca", "doctor", "--check") as cid:
        code = wait_exit(cid, 300)
        print(engine("logs", cid))
        if code != 0:
            raise SystemExit(f"legoeca doctor --check failed in the image (exit {code})")
    t = stage("doctor --check in the image passed", t)

    with tempfile.TemporaryDirectory(prefix="legoeca-image-test-") as tmp:
        tmp_path = Path(tmp)
        os.chown(tmp_path, UID, UID)  # the container's user writes the shards
        port = free_port()
        address = f"tcp://127.0.0.1:{port}"
        scheduler = subprocess.Popen(
            [BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port)]
            + ["--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=(tmp_path / "scheduler.log").open("w"),
        )
        try:
            worker = ["dask", "worker", address, "--nworkers", "2", "--nthreads", "1"]
            worker += ["--memory-limit", "0", "--no-dashboard"]
            mount = ["--network=host", "-v", f"{tmp}:{tmp}"]
            with container(*mount, IMAGE, *worker) as cid:
                where = workers_of(address)
                t = stage(f"the container's workers joined the host's scheduler: {where}", t)
                dask_out = tmp_path / "dask"
                dask_out.mkdir()
                os.chown(dask_out, UID, UID)
                dask_run = [BIN / "legoeca", "generate", *RUN, "--out", dask_out]
                dask_run += ["--executor", "dask", "--scheduler", address]
                done = subprocess.run(dask_run, capture_output=True, text=True)
                if done.returncode != 0:
                    print(engine("logs", cid))
                    raise SystemExit(f"generate through the container failed: {done.stderr}")
                print(done.stdout.strip())
                t = stage("generate --executor dask through the container's worker", t)
            local_out = tmp_path / "local"
            done = subprocess.run(
                [BIN / "legoeca", "generate", *RUN, "--out", local_out],
                capture_output=True,
                text=True,
            )
            if done.returncode != 0:
                raise SystemExit(f"the local run failed: {done.stderr}")
            t = stage("the same generate locally (2 loky workers)", t)
        finally:
            scheduler.terminate()
            scheduler.wait(timeout=30)
        names = same_dataset(dask_out, local_out)
        stage(f"byte-identical: {', '.join(names)}", t)
    print(f"image-test: passed in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()

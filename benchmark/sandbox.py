"""The sealed corrector process: a corrector runs in a fresh child that never held ground truth.

:class:`SandboxedCorrector` starts one new interpreter (``subprocess``, never ``fork``: a
forked child would inherit the harness's memory) with a scrubbed environment, an empty
working folder and no harness arguments. Before it imports anything of the plug-in, the child
seals itself (Linux): new mount, pid, network and IPC namespaces, a read-only file system,
a fresh ``/proc`` that shows no harness process, an empty read-only tmpfs over every hidden
path (the dataset and output folders), a minimal ``/dev`` without disks, and then a nested
user namespace that locks those mounts, with ``no_new_privs``. Only then does it build its
own catalog, renderer and corrector, and serve one request at a time over a pipe. Where
namespaces are not available it is a plain spawned process (``sandbox == "process"``) and a
:class:`SandboxWarning` says so.

This module is the harness's end of the proxy, :class:`SandboxedCorrector`; the child's loop
is :mod:`benchmark.sandbox_child`, which this one starts by name and never imports. The
bytes on the pipe are :mod:`benchmark.wire`'s (answers in the plain format of
:mod:`benchmark.answers`, checked by the harness like any answer), the namespaces
:mod:`benchmark.seal`'s; the child builds its corrector as an in-process run does
(:func:`benchmark.registry.open_built_corrector`), under the limits of docs/reference/seal.md
"Limits". What the seal does and does not cover: docs/reference/seal.md.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from benchmark import wire
from benchmark.config import DEFAULT_CPU_S, DEFAULT_MEMORY_GIB
from benchmark.errors import BenchError

#: Environment variables the child keeps (what GL, CUDA, BLAS and locales need); all others
#: are dropped, and so is any kept one whose value names a hidden path.
KEEP_ENV = frozenset(
    {
        "PATH",
        "LANG",
        "LC_ALL",
        "LC_CTYPE",
        "TZ",
        "LD_LIBRARY_PATH",
        "PYOPENGL_PLATFORM",
        "DISPLAY",
        "CUDA_VISIBLE_DEVICES",
        "OMP_NUM_THREADS",
        "MKL_NUM_THREADS",
    }
)
KEEP_ENV_PREFIXES = (
    "LEGOECA_",
    "MESA_",
    "LIBGL_",
    "GALLIUM_",
    "EGL_",
    "__EGL_",
    "__GLX_",
    "NVIDIA_",
    "OPENBLAS_",  # OPENBLAS_CORETYPE / _L2_SIZE keep old OpenBLAS builds correct
)

DEFAULT_TIMEOUT_S = 600.0  # one correct() call
DEFAULT_START_TIMEOUT_S = 300.0  # interpreter, GL context, plug-in import and build
MAX_ANSWER_BYTES = 16 * 2**20


class SandboxWarning(UserWarning):
    """The corrector runs in a plain process: the OS refused the namespaces of the seal."""


class SandboxedCorrector:
    """A corrector built and run in a sealed child process; use it as a context manager.

    ``spec`` is resolved in the child only (a plug-in's import never runs in the harness).
    ``hidden_paths`` are covered by empty read-only folders in the child. ``timeout_s``
    bounds each ``correct`` call, ``start_timeout_s`` the start; a crash, a hang past the
    timeout or an exception of the corrector is a one-line :class:`BenchError`.
    ``namespaces=False`` asks for the plain process (``sandbox == "process"``) directly.
    """

    name: str
    needs: frozenset[str]
    wants_ground_truth: bool
    sandbox: str

    def __init__(
        self,
        spec: str,
        image_size: int,
        backend: str | None = None,
        hidden_paths: Sequence[Path | str] = (),
        *,
        options: Mapping[str, Any] | None = None,
        namespaces: bool = True,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        start_timeout_s: float = DEFAULT_START_TIMEOUT_S,
        memory_gib: float = DEFAULT_MEMORY_GIB,
        cpu_s: float = DEFAULT_CPU_S,
    ) -> None:
        self.spec = spec
        self.timeout_s = float(timeout_s)
        self.memory_gib, self.cpu_s = float(memory_gib), float(cpu_s)
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        hidden = [os.path.realpath(p) for p in hidden_paths]
        self._workdir: str | None = tempfile.mkdtemp(prefix="legoeca-corrector-")
        ours, theirs = socket.socketpair()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-c", _CHILD_CODE, _package_root(), str(theirs.fileno())],
                env=child_environment(hidden),
                cwd="/",
                stdin=subprocess.DEVNULL,
                pass_fds=(theirs.fileno(),),
                start_new_session=True,
            )
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        boot = {
            "spec": spec,
            "image_size": int(image_size),
            "backend": backend,
            "options": dict(options or {}),  # plain values, read by the child's own pickle
            "hidden": hidden,
            "sys_path": _child_sys_path(hidden),
            "namespaces": bool(namespaces),
            "workdir": self._workdir,
            "memory_bytes": int(self.memory_gib * 2**30),
            "cpu_s": self.cpu_s,
        }
        try:
            self._conn.send_bytes(pickle.dumps(boot))
            hello = self._receive(start_timeout_s, "while starting", "hello")
        except BaseException:
            self.close()
            raise
        try:
            self.name = _expect(hello, "name", str)
            self.needs = frozenset(_expect(hello, "needs", list))
            self.wants_ground_truth = _expect(hello, "wants_ground_truth", bool)
            self.sandbox = _expect(hello, "sandbox", str)
            detail = _expect(hello, "detail", str)
        except BenchError:
            self.close()
            raise
        if not all(isinstance(n, str) for n in self.needs):
            self.close()
            raise BenchError(f"corrector {spec!r}: its needs are not strings")
        if self.sandbox != "namespaces":
            warnings.warn(
                f"corrector {spec!r} runs in a plain process, not sealed ({detail})",
                SandboxWarning,
                stacklevel=2,
            )

    # -- the corrector interface ---------------------------------------------------------------

    def correct(self, view: Any) -> Any:
        """The corrector's answer to one step view, run in the child, in the plain format
        of :mod:`benchmark.answers` (checked by the harness, as every answer is)."""
        return self._call(("correct", view), f"correcting step {view.step}")

    def correct_with_truth(self, view: Any, truth: Any) -> Any:
        """The oracle channel: the step's truth goes to the child only for such correctors."""
        if not self.wants_ground_truth:
            raise BenchError(f"corrector {self.name!r} does not take ground truth")
        return self._call(("truth", view, truth), f"correcting step {view.step}")

    # -- lifetime ------------------------------------------------------------------------------

    def close(self, grace_s: float = 10.0) -> None:
        """Ask the child to close its corrector and exit; kill it if it has not within
        ``grace_s`` (0: at once, for a child that is not listening); tidy up."""
        proc, conn, self._proc, self._conn = self._proc, self._conn, None, None
        if conn is not None:
            with contextlib.suppress(OSError, ValueError):
                conn.send_bytes(pickle.dumps(("close",)))
        if proc is not None:
            try:
                proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                _kill(proc)
            _kill(proc)  # the process group: nothing the corrector started outlives it
        if conn is not None:
            conn.close()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def __enter__(self) -> SandboxedCorrector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # -- internals -----------------------------------------------------------------------------

    def _call(self, request: tuple, doing: str) -> Any:
        if self._conn is None:
            raise BenchError(f"corrector {self.spec!r} is closed")
        try:
            self._conn.send_bytes(wire.dump_request(request))
        except OSError:
            raise self._failure(doing) from None
        from benchmark.answers import PlainAnswer

        return PlainAnswer.from_wire(self._receive(self.timeout_s, doing))

    def _receive(self, timeout: float, doing: str, expect: str = "ok") -> Any:
        """The child's next answer (plain data); its error or death becomes a BenchError."""
        conn = self._conn
        assert conn is not None
        try:
            ready = conn.poll(timeout)
            data = conn.recv_bytes(MAX_ANSWER_BYTES) if ready else None
        except (EOFError, OSError):
            raise self._failure(doing) from None
        if data is None:
            self.close(grace_s=0)  # still busy with the request: it would not read "close"
            raise BenchError(
                f"corrector {self.spec!r} gave no answer within {timeout:g} s {doing}; stopped it"
            )
        try:
            kind, payload = wire.load_reply(data)
        except Exception as exc:
            self.close()
            raise BenchError(f"corrector {self.spec!r} sent an unreadable answer ({exc})") from None
        if kind == "error":
            raise BenchError(str(payload))
        if kind != expect:
            self.close()
            raise BenchError(f"corrector {self.spec!r} sent {kind!r} instead of {expect!r}")
        return payload

    def _failure(self, doing: str) -> BenchError:
        """The error for a child that hung up: how it ended, once it is gone."""
        proc = self._proc
        code: int | None = None
        if proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                code = proc.wait(timeout=5)
        self.close()
        if code is not None and code in (-signal.SIGXCPU, 128 + signal.SIGXCPU):
            return BenchError(
                f"corrector {self.spec!r} went past its CPU-time limit of {self.cpu_s:g} s "
                f"{doing} (legoeca-bench run --cpu-limit); stopped it"
            )
        hint = ""
        if code is not None and code in (
            -signal.SIGSEGV,
            128 + signal.SIGSEGV,
            -signal.SIGABRT,
            128 + signal.SIGABRT,
        ):
            # C code that finds no memory often crashes instead of raising MemoryError
            hint = (
                f" (if it ran out of its memory limit of {self.memory_gib:g} GiB: "
                "legoeca-bench run --memory-limit)"
            )
        return BenchError(f"corrector {self.spec!r} stopped {doing}: {_describe_exit(code)}{hint}")


def child_environment(hidden: Sequence[str] = ()) -> dict[str, str]:
    """The child's environment: the kept variables of this one, none naming a hidden path."""
    out = {}
    for key, value in os.environ.items():
        if key not in KEEP_ENV and not key.startswith(KEEP_ENV_PREFIXES):
            continue
        if any(h and h in value for h in hidden):
            continue
        out[key] = value
    return out


def _package_root() -> str:
    """The folder that holds the ``benchmark`` package (the child's first import path)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child_sys_path(hidden: Sequence[str]) -> list[str]:
    """This process's import path, absolute, without entries inside hidden paths."""
    out = []
    for entry in sys.path:
        path = os.path.realpath(entry or os.getcwd())
        if not any(path == h or path.startswith(h.rstrip("/") + "/") for h in hidden):
            out.append(path)
    return out


def _expect(hello: Any, key: str, kind: type) -> Any:
    value = hello.get(key) if isinstance(hello, dict) else None
    if not isinstance(value, kind):
        raise BenchError(f"corrector sandbox: bad start message (field {key!r})")
    return value


def _kill(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "its process does not answer"
    if code < 0 or code > 128:
        sig = -code if code < 0 else code - 128
        with contextlib.suppress(ValueError):
            return f"killed by signal {sig} ({signal.Signals(sig).name})"
    return f"its process exited with status {code}"


# Run as ``python -I -c _CHILD_CODE <package root> <fd>``: nothing else on the command line.
_CHILD_CODE = (
    "import sys; sys.path.insert(0, sys.argv[1]); "
    "from benchmark.sandbox_child import main; main(int(sys.argv[2]))"
)

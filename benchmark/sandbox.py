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

Requests carry pickled :class:`~benchmark.correctors.base.StepView` objects (the shape goes
as its placements, rebuilt on the child's own catalog); answers come back as plain data
(strings, numbers, lists) read with an unpickler that refuses every global, so a corrector
cannot run code in the harness. What the seal does and does not cover: docs/SEAL.md.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import math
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

_CLONE_NEWNS = 0x00020000
_CLONE_NEWIPC = 0x08000000
_CLONE_NEWUSER = 0x10000000
_CLONE_NEWPID = 0x20000000
_CLONE_NEWNET = 0x40000000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC = 1, 2, 4, 8
_MS_BIND, _MS_MOVE, _MS_REMOUNT, _MS_REC, _MS_PRIVATE = 4096, 8192, 32, 16384, 1 << 18
_SYS_MOUNT_SETATTR, _AT_FDCWD, _AT_RECURSIVE, _MOUNT_ATTR_RDONLY = 442, -100, 0x8000, 1
_PR_SET_PDEATHSIG, _PR_SET_DUMPABLE, _PR_SET_NO_NEW_PRIVS = 1, 4, 38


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

    def correct(self, view: Any) -> list:
        """The corrector's decisions for one step view, run in the child."""
        return self._call(("correct", view), f"correcting step {view.step}")

    def correct_with_truth(self, view: Any, truth: Any) -> list:
        """The oracle channel: the step's truth goes to the child only for such correctors."""
        if not self.wants_ground_truth:
            raise BenchError(f"corrector {self.name!r} does not take ground truth")
        return self._call(("truth", view, truth), f"correcting step {view.step}")

    # -- lifetime ------------------------------------------------------------------------------

    def close(self) -> None:
        """Ask the child to close its corrector and exit; kill it if it does not; tidy up."""
        proc, conn, self._proc, self._conn = self._proc, self._conn, None, None
        if conn is not None:
            with contextlib.suppress(OSError, ValueError):
                conn.send_bytes(pickle.dumps(("close",)))
        if proc is not None:
            try:
                proc.wait(timeout=10)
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

    def _call(self, request: tuple, doing: str) -> list:
        if self._conn is None:
            raise BenchError(f"corrector {self.spec!r} is closed")
        buf = io.BytesIO()
        _ViewPickler(buf, pickle.HIGHEST_PROTOCOL).dump(request)
        try:
            self._conn.send_bytes(buf.getbuffer())
        except OSError:
            raise self._failure(doing) from None
        return _decode_decisions(self._receive(self.timeout_s, doing), self.name)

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
            self.close()
            raise BenchError(
                f"corrector {self.spec!r} gave no answer within {timeout:g} s {doing}; stopped it"
            )
        try:
            kind, payload = _PlainUnpickler(io.BytesIO(data)).load()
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
        return BenchError(f"corrector {self.spec!r} stopped {doing}: {_describe_exit(code)}")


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


# ----------------------------------------------------------------------------- parent side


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


class _ViewPickler(pickle.Pickler):
    """Pickles requests; the catalog goes by name and a shape as its placements."""

    def persistent_id(self, obj: Any) -> str | None:
        from legoeca.parts import Catalog

        return "catalog" if isinstance(obj, Catalog) else None

    def reducer_override(self, obj: Any) -> Any:
        from legoeca.assembly import Assembly

        if type(obj) is Assembly:
            return _rebuild_shape, (list(obj.placements), obj.catalog)
        return NotImplemented


class _PlainUnpickler(pickle.Unpickler):
    """Reads the child's answers: plain containers, strings and numbers; no global, ever."""

    def find_class(self, module: str, name: str) -> Any:
        raise pickle.UnpicklingError(f"refused {module}.{name}")

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("refused a persistent id")


def _decode_decisions(payload: Any, name: str) -> list:
    """(status, Pose) pairs from the child's plain answer (a ``None`` pose is passed on for
    the answer check to refuse, docs/BENCHMARK.md "Answers")."""
    from legoeca.assembly import Pose

    if not isinstance(payload, list):
        raise BenchError(f"corrector {name!r}: malformed answer from its process")
    out = []
    for i, item in enumerate(payload):
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
            raise BenchError(f"corrector {name!r}: malformed decision {i} from its process")
        status, pose = item
        if pose is not None:
            if not (isinstance(pose, tuple) and len(pose) == 4 and _plain_numbers(pose)):
                raise BenchError(f"corrector {name!r}: decision {i} has a malformed pose")
            if not 0 <= pose[3] <= 3:  # Pose() would fold it; the answer check must see it
                raise BenchError(f"corrector {name!r}: decision {i} field yaw: {pose[3]} not 0-3")
            try:
                pose = Pose(pose[0], pose[1], pose[2], pose[3])
            except ValueError as exc:
                raise BenchError(f"corrector {name!r}: decision {i} pose: {exc}") from None
        out.append((status, pose))
    return out


def _plain_numbers(values: tuple) -> bool:
    x, y, z, yaw = values
    return (
        all(type(v) in (int, float) and math.isfinite(v) for v in (x, z))
        and type(y) is int
        and type(yaw) is int
    )


def _rebuild_shape(placements: list, catalog: Any) -> Any:
    """The child's copy of a shape: the same placements added the same way, on its catalog."""
    from legoeca.assembly import Assembly

    return Assembly.from_placements(placements, catalog, check=False)


# ----------------------------------------------------------------------------- child side

# Run as ``python -I -c _CHILD_CODE <package root> <fd>``: nothing else on the command line.
_CHILD_CODE = (
    "import sys; sys.path.insert(0, sys.argv[1]); "
    "from benchmark.sandbox import _child_main; _child_main(int(sys.argv[2]))"
)


class _ChildUnpickler(pickle.Unpickler):
    """Reads requests in the child; the catalog name maps to the child's own catalog."""

    def __init__(self, file: Any, catalog: Any) -> None:
        super().__init__(file)
        self._catalog = catalog

    def persistent_load(self, pid: Any) -> Any:
        if pid != "catalog":
            raise pickle.UnpicklingError(f"unknown persistent id {pid!r}")
        return self._catalog


def _child_main(fd: int) -> None:
    """The child: seal, build the corrector, then answer requests until told to close."""
    conn = Connection(fd)
    boot = pickle.loads(conn.recv_bytes())
    sys.path[:] = boot["sys_path"]
    workdir = boot["workdir"]
    sandbox, detail = "process", "namespaces not asked for"
    if boot["namespaces"]:
        sandbox, detail = _seal(boot["hidden"], fd, workdir)
    limits = _Limits(boot["memory_bytes"], boot["cpu_s"], boot["spec"])
    limits.apply()
    os.chdir(workdir)
    os.environ["HOME"] = workdir
    os.environ["TMPDIR"] = workdir
    sys.argv = ["legoeca-corrector"]

    def send(kind: str, payload: Any) -> None:
        conn.send_bytes(pickle.dumps((kind, payload), pickle.HIGHEST_PROTOCOL))

    try:
        corrector, renderer, catalog = _build(
            boot["spec"], boot["image_size"], boot["backend"], boot["options"]
        )
    except Exception as exc:
        if isinstance(exc, MemoryError):
            exc = limits.memory_message("while starting")
        elif not _is_user_error(exc):
            exc = f"corrector {boot['spec']!r} failed to build: {type(exc).__name__}: {exc}"
        send("error", _one_line(exc))
        return
    from benchmark.correctors.base import uses_ground_truth

    name = corrector.name
    send(
        "hello",
        {
            "name": name,
            "needs": sorted(str(n) for n in getattr(corrector, "needs", frozenset())),
            "wants_ground_truth": uses_ground_truth(corrector),
            "sandbox": sandbox,
            "detail": detail,
        },
    )
    try:
        while True:
            try:
                request = _ChildUnpickler(io.BytesIO(conn.recv_bytes()), catalog).load()
            except EOFError:
                return
            if request[0] == "close":
                return
            limits.new_call()
            try:
                if request[0] == "truth":
                    decisions = corrector.correct_with_truth(request[1], request[2])
                else:
                    decisions = corrector.correct(request[1])
                answer = _encode_decisions(decisions, name)
            except BaseException as exc:  # noqa: B036 - SystemExit of a plug-in is its error too
                if isinstance(exc, KeyboardInterrupt):
                    raise
                if isinstance(exc, MemoryError):
                    send("error", limits.memory_message(f"correcting step {request[1].step}"))
                    return  # what it allocated may still be held: the process ends here
                send("error", _one_line(f"corrector {name!r} raised {type(exc).__name__}: {exc}"))
                continue
            send("ok", answer)
    finally:
        for obj in (corrector, renderer):
            with contextlib.suppress(Exception):
                close = getattr(obj, "close", None)
                if close is not None:
                    close()


class _Limits:
    """The child's resource limits (docs/SEAL.md "Limits"): the memory one once, the CPU one
    as a soft limit set again before each call (SIGXCPU ends the process past it)."""

    def __init__(self, memory_bytes: int, cpu_s: float, spec: str) -> None:
        self.memory_bytes, self.cpu_s, self.spec = memory_bytes, cpu_s, spec

    def apply(self) -> None:
        import resource

        _, hard = resource.getrlimit(resource.RLIMIT_DATA)
        limit = (
            self.memory_bytes if hard == resource.RLIM_INFINITY else min(hard, self.memory_bytes)
        )
        resource.setrlimit(resource.RLIMIT_DATA, (limit, hard))
        self.new_call()

    def new_call(self) -> None:
        """Allow ``cpu_s`` more CPU seconds from now."""
        import resource

        use = resource.getrusage(resource.RUSAGE_SELF)
        soft = math.ceil(use.ru_utime + use.ru_stime + self.cpu_s)
        _, hard = resource.getrlimit(resource.RLIMIT_CPU)
        if hard != resource.RLIM_INFINITY:
            soft = min(soft, hard)
        resource.setrlimit(resource.RLIMIT_CPU, (soft, hard))

    def memory_message(self, doing: str) -> str:
        gib = self.memory_bytes / 2**30
        return (
            f"corrector {self.spec!r} went past its memory limit of {gib:g} GiB {doing} "
            "(legoeca-bench run --memory-limit); stopped it"
        )


def _build(
    spec: str, image_size: int, backend: str | None, options: dict[str, str]
) -> tuple[Any, Any, Any]:
    """The child's catalog, renderer and corrector (the one place a corrector is built)."""
    from benchmark.correctors.base import CorrectorEnv
    from benchmark.registry import build_corrector
    from legoeca.parts import default_catalog
    from legoeca.render import Renderer

    catalog = default_catalog()
    renderer = Renderer(image_size, image_size, backend=backend)
    env = CorrectorEnv(renderer=renderer, catalog=catalog, image_size=image_size, options=options)
    return build_corrector(spec, env), renderer, catalog


def _encode_decisions(decisions: Any, name: str) -> list:
    """A corrector's answer as plain data: [(status, (x, y, z, yaw) | None), ...]."""
    from legoeca.assembly import Pose

    try:
        items = list(decisions)
    except TypeError:
        raise BenchError(f"corrector {name!r} must return a list of (status, pose)") from None
    out = []
    for i, item in enumerate(items):
        try:
            status, pose = item
        except (TypeError, ValueError):
            raise BenchError(
                f"corrector {name!r}: decision {i} is not a (status, pose) pair"
            ) from None
        if not isinstance(status, str):
            raise BenchError(f"corrector {name!r}: decision {i} status {status!r} is not a str")
        if pose is not None and type(pose) is not Pose:
            raise BenchError(
                f"corrector {name!r}: decision {i} pose is a {type(pose).__name__}, not a Pose"
            )
        plain = None if pose is None else (pose.x, pose.y, pose.z, pose.yaw)
        out.append((str(status), plain))
    return out


def _is_user_error(exc: BaseException) -> bool:
    from legoeca.errors import UserError

    return isinstance(exc, UserError)


def _one_line(message: Any) -> str:
    return " ".join(str(message).split())


# ----------------------------------------------------------------------------- the seal


def _seal(hidden: Sequence[str], keep_fd: int, workdir: str) -> tuple[str, str]:
    """Enter the namespaces and drop privileges; returns (sandbox, detail) in the server.

    Forks twice: the first process waits outside the new pid namespace, the second is its
    pid 1 (it mounts, then only reaps), the third serves. The inherited file system becomes
    read-only; on top come a fresh /proc, empty read-only covers over the hidden paths and
    /run, a minimal /dev and a private writable working folder. A failure before anything
    changed leaves a plain process; a later one is reported the same way (``"process"``).
    """
    libc = ctypes.CDLL(None, use_errno=True)
    root = os.geteuid() == 0
    uid, gid = os.getuid(), os.getgid()
    flags = _CLONE_NEWNS | _CLONE_NEWPID | _CLONE_NEWNET | _CLONE_NEWIPC
    try:
        _check(libc.unshare(flags | (0 if root else _CLONE_NEWUSER)), "unshare")
    except OSError as exc:
        return "process", str(exc)
    failure = ""
    try:
        if not root:
            _map_ids(uid, gid)
        _check(libc.mount(None, b"/", None, _MS_REC | _MS_PRIVATE, None), "private mounts")
    except OSError as exc:
        failure = str(exc)
    _fork_and_wait(keep_fd, libc)  # returns in the new namespace's pid 1
    if not failure:
        try:
            _mount_files(libc, hidden, workdir)
        except OSError as exc:
            failure = str(exc)
    _fork_and_wait(keep_fd, libc)  # pid 1 reaps; the server goes on
    try:
        _drop_privileges(libc)
    except OSError as exc:
        failure = failure or str(exc)
    if failure:
        return "process", f"namespaces incomplete: {failure}"
    return "namespaces", "mount, pid, network and IPC namespaces; hidden paths covered"


def _mount_files(libc: Any, hidden: Sequence[str], workdir: str) -> None:
    """The child's view of the file system (see :func:`_seal`)."""
    _readonly_tree(libc, "/")
    safe = _MS_NOSUID | _MS_NODEV | _MS_NOEXEC
    if libc.mount(b"proc", b"/proc", b"proc", safe, b"subset=pid") != 0:
        _check(libc.mount(b"proc", b"/proc", b"proc", safe, None), "mount /proc")
    for path in [*hidden, "/run"]:
        _hide(libc, path)
    _check(
        libc.mount(b"tmpfs", workdir.encode(), b"tmpfs", _MS_NOSUID | _MS_NODEV, b"mode=0700"),
        "mount the working folder",
    )
    _fresh_dev(libc, workdir)


def _readonly_tree(libc: Any, path: str) -> None:
    """Make every mount at and under ``path`` read-only (mount_setattr, Linux 5.12+)."""
    attr = (ctypes.c_uint64 * 4)(_MOUNT_ATTR_RDONLY, 0, 0, 0)
    result = libc.syscall(
        _SYS_MOUNT_SETATTR, _AT_FDCWD, path.encode(), _AT_RECURSIVE, ctypes.byref(attr), 32
    )
    _check(result, "read-only file system")


def _fresh_dev(libc: Any, workdir: str) -> None:
    """Replace /dev by a tmpfs holding only the harmless nodes and the GPU ones (no disks)."""
    stage = os.path.join(workdir, ".dev")
    os.mkdir(stage)
    _check(libc.mount(b"tmpfs", stage.encode(), b"tmpfs", _MS_NOSUID, b"mode=0755"), "/dev")
    nodes = ["null", "zero", "full", "random", "urandom", "tty"]
    nodes += [os.path.relpath(p, "/dev") for p in _device_nodes()]
    for name in nodes:
        source = os.path.join("/dev", name)
        target = os.path.join(stage, name)
        if os.path.isdir(source):
            os.makedirs(target, exist_ok=True)
        elif os.path.exists(source):
            os.makedirs(os.path.dirname(target), exist_ok=True)
            open(target, "w").close()
        else:
            continue
        _check(libc.mount(source.encode(), target.encode(), None, _MS_BIND, None), source)
    for name, to in (("fd", "/proc/self/fd"), ("stdin", "/proc/self/fd/0")):
        os.symlink(to, os.path.join(stage, name))
    os.symlink("/proc/self/fd/1", os.path.join(stage, "stdout"))
    os.symlink("/proc/self/fd/2", os.path.join(stage, "stderr"))
    os.mkdir(os.path.join(stage, "shm"))
    shm = os.path.join(stage, "shm").encode()
    _check(libc.mount(b"tmpfs", shm, b"tmpfs", _MS_NOSUID | _MS_NODEV, b"mode=1777"), "/dev/shm")
    _check(libc.mount(stage.encode(), b"/dev", None, _MS_MOVE, None), "move /dev")
    os.rmdir(stage)


def _fork_and_wait(keep_fd: int, libc: Any) -> None:
    """Fork; the parent closes the pipe, waits for the child and exits with its status."""
    pid = os.fork()
    if pid == 0:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        return
    os.close(keep_fd)
    libc.prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0)  # nothing may ptrace or read this process
    code = 1
    while True:
        try:
            done, status = os.wait()
        except ChildProcessError:
            break
        if done == pid:
            code = os.waitstatus_to_exitcode(status)
            code = 128 - code if code < 0 else code
            break
    os._exit(code)


def _hide(libc: Any, path: str) -> None:
    """Cover a folder with an empty read-only tmpfs, a file with an empty read-only one."""
    target = path.encode()
    flags = _MS_RDONLY | _MS_NOSUID | _MS_NODEV | _MS_NOEXEC
    if os.path.isdir(path):
        _check(libc.mount(b"tmpfs", target, b"tmpfs", flags, b"size=4k,mode=0555"), path)
    elif os.path.exists(path):
        _check(libc.mount(b"/dev/null", target, None, _MS_BIND, None), path)
        _check(libc.mount(None, target, None, _MS_BIND | _MS_REMOUNT | flags, None), path)


def _drop_privileges(libc: Any) -> None:
    """Enter a nested user namespace: no capability over the mounts above, which it locks
    (read-only and covered stay so); then no_new_privs, so no setuid binary helps."""
    uid, gid = os.geteuid(), os.getegid()  # as seen here, before the new namespace
    _check(libc.unshare(_CLONE_NEWUSER | _CLONE_NEWNS), "nested user namespace")
    _map_ids(uid, gid)
    _check(libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0), "no_new_privs")
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def _device_nodes() -> list[str]:
    """GPU device nodes a renderer or a learned corrector may open."""
    out = []
    if os.path.isdir("/dev/dri"):
        out.append("/dev/dri")
    with contextlib.suppress(OSError):
        out += [os.path.join("/dev", n) for n in os.listdir("/dev") if n.startswith("nvidia")]
    return out


def _map_ids(uid: int, gid: int) -> None:
    """Map this user to root inside the user namespace just entered."""
    with open("/proc/self/setgroups", "w") as f:
        f.write("deny")
    with open("/proc/self/uid_map", "w") as f:
        f.write(f"0 {uid} 1")
    with open("/proc/self/gid_map", "w") as f:
        f.write(f"0 {gid} 1")


def _check(result: int, what: str) -> None:
    if result != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")

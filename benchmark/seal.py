"""The Linux seal of the corrector's process (docs/reference/seal.md): namespaces, a read-only file
system with the hidden paths covered, a fresh /proc and /dev, then a nested user namespace that
locks it all, with no_new_privs. :func:`seal` runs in the child before it imports any plug-in."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
from collections.abc import Sequence
from typing import Any

_CLONE_NEWNS = 0x00020000
_CLONE_NEWIPC = 0x08000000
_CLONE_NEWUSER = 0x10000000
_CLONE_NEWPID = 0x20000000
_CLONE_NEWNET = 0x40000000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC = 1, 2, 4, 8
_MS_BIND, _MS_MOVE, _MS_REMOUNT, _MS_REC, _MS_PRIVATE = 4096, 8192, 32, 16384, 1 << 18
_SYS_MOUNT_SETATTR, _AT_FDCWD, _AT_RECURSIVE, _MOUNT_ATTR_RDONLY = 442, -100, 0x8000, 1
_PR_SET_PDEATHSIG, _PR_SET_DUMPABLE, _PR_SET_NO_NEW_PRIVS = 1, 4, 38


def seal(hidden: Sequence[str], keep_fd: int, workdir: str, tmpfs_bytes: int) -> tuple[str, str]:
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
            _mount_files(libc, hidden, workdir, tmpfs_bytes)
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


def _mount_files(libc: Any, hidden: Sequence[str], workdir: str, tmpfs_bytes: int) -> None:
    """The child's view of the file system (see :func:`seal`)."""
    size = f"size={tmpfs_bytes}".encode()  # each tmpfs folder holds at most the memory limit
    _readonly_tree(libc, "/")
    safe = _MS_NOSUID | _MS_NODEV | _MS_NOEXEC
    if libc.mount(b"proc", b"/proc", b"proc", safe, b"subset=pid") != 0:
        _check(libc.mount(b"proc", b"/proc", b"proc", safe, None), "mount /proc")
    for path in [*hidden, "/run"]:
        _hide(libc, path)
    _check(
        libc.mount(
            b"tmpfs", workdir.encode(), b"tmpfs", _MS_NOSUID | _MS_NODEV, size + b",mode=0700"
        ),
        "mount the working folder",
    )
    _fresh_dev(libc, workdir, size)


def _readonly_tree(libc: Any, path: str) -> None:
    """Make every mount at and under ``path`` read-only (mount_setattr, Linux 5.12+)."""
    attr = (ctypes.c_uint64 * 4)(_MOUNT_ATTR_RDONLY, 0, 0, 0)
    result = libc.syscall(
        _SYS_MOUNT_SETATTR, _AT_FDCWD, path.encode(), _AT_RECURSIVE, ctypes.byref(attr), 32
    )
    _check(result, "read-only file system")


def _fresh_dev(libc: Any, workdir: str, size: bytes) -> None:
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
    _check(
        libc.mount(b"tmpfs", shm, b"tmpfs", _MS_NOSUID | _MS_NODEV, size + b",mode=1777"),
        "/dev/shm",
    )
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

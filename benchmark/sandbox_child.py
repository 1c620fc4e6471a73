"""The sealed corrector's own process: the far end of :class:`benchmark.sandbox.SandboxedCorrector`.

Started by the proxy as ``python -I -c CODE <package root> <fd>``, :func:`main` reads its boot
message, seals itself (:func:`benchmark.seal.seal`) before it imports anything of the
plug-in, sets its limits (docs/reference/seal.md "Limits"), builds the corrector as an
in-process run does (:func:`benchmark.registry.open_built_corrector`), says hello, and then
answers one request at a time in :mod:`benchmark.wire`'s bytes until told to close. Every
failure of the corrector goes back as one line; the proxy turns it into a :class:`BenchError`.
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import sys
from multiprocessing.connection import Connection
from typing import Any

from benchmark import wire


def main(fd: int) -> None:
    """The child: seal, build the corrector, then answer requests until told to close."""
    conn = Connection(fd)
    boot = pickle.loads(conn.recv_bytes())
    sys.path[:] = boot["sys_path"]
    workdir = boot["workdir"]
    sandbox, detail = "process", "namespaces not asked for"
    if boot["namespaces"]:
        from benchmark.seal import seal

        sandbox, detail = seal(boot["hidden"], fd, workdir, boot["memory_bytes"])
    limits = Limits(boot["memory_bytes"], boot["cpu_s"], boot["spec"])
    limits.apply()
    os.chdir(workdir)
    os.environ["HOME"] = workdir
    os.environ["TMPDIR"] = workdir
    sys.argv = ["legoeca-corrector"]

    def send(kind: str, payload: Any) -> None:
        conn.send_bytes(wire.dump_reply(kind, payload))

    from benchmark.answers import to_plain
    from benchmark.correctors.base import uses_ground_truth
    from benchmark.registry import open_built_corrector

    with contextlib.ExitStack() as stack:
        try:
            built = open_built_corrector(
                boot["spec"], boot["image_size"], boot["options"], backend=boot["backend"]
            )
            corrector, catalog = stack.enter_context(built)
        except Exception as exc:
            if isinstance(exc, MemoryError):
                exc = limits.memory_message("while starting")
            elif not _is_user_error(exc):
                exc = f"corrector {boot['spec']!r} failed to build: {type(exc).__name__}: {exc}"
            send("error", _one_line(exc))
            return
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
        while True:
            try:
                request = wire.load_request(conn.recv_bytes(), catalog)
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
                answer = to_plain(decisions).to_wire()
            except BaseException as exc:  # noqa: B036 - SystemExit of a plug-in is its error too
                if isinstance(exc, KeyboardInterrupt):
                    raise
                if isinstance(exc, MemoryError):
                    send("error", limits.memory_message(f"correcting step {request[1].step}"))
                    return  # what it allocated may still be held: the process ends here
                send("error", _one_line(f"corrector {name!r} raised {type(exc).__name__}: {exc}"))
                continue
            send("ok", answer)


class Limits:
    """The child's resource limits (docs/reference/seal.md "Limits"): the memory one once, the
    CPU one as a soft limit set again before each call (SIGXCPU ends the process past it)."""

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
        """The one line for a corrector past its memory limit; the limit is eased a little,
        so that the line can still be sent (the process ends right after)."""
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_DATA)
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_DATA, (min(hard, soft + 2**28), hard))
        gib = self.memory_bytes / 2**30
        return (
            f"corrector {self.spec!r} went past its memory limit of {gib:g} GiB {doing} "
            "(legoeca-bench run --memory-limit); stopped it"
        )


def _is_user_error(exc: BaseException) -> bool:
    from legoeca.errors import UserError

    return isinstance(exc, UserError)


def _one_line(message: Any) -> str:
    return " ".join(str(message).split())

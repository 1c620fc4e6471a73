"""Test-only correctors that break the sealed corrector's limits (tests/test_limits.py): one
allocates without bound, one spins; both would take the machine without the limits."""

from __future__ import annotations


class Grabber:
    """Allocates 64 MiB after 64 MiB (touched) until something stops it."""

    name = "grabber"

    def __init__(self, env) -> None:
        self.held: list[bytearray] = []

    def correct(self, view):
        while True:
            self.held.append(bytearray(b"\x01") * (64 * 2**20))


class Spinner:
    """Spins on the CPU forever, never allocating."""

    name = "spinner"

    def __init__(self, env) -> None:
        pass

    def correct(self, view):
        n = 0
        while True:
            n += 1


class ShmFiller:
    """Fills /dev/shm (a tmpfs: memory) 64 MiB at a time; says how far it got."""

    name = "shm-filler"

    def __init__(self, env) -> None:
        pass

    def correct(self, view):
        chunk, written = b"\x01" * (64 * 2**20), 0
        try:
            with open("/dev/shm/fill", "wb") as f:
                while True:
                    f.write(chunk)
                    f.flush()
                    written += len(chunk)
        except OSError as exc:
            raise RuntimeError(f"full after {written // 2**20} MiB ({exc.strerror})") from None

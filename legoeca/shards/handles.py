"""HDF5 files opened lazily, once per process, for the datasets that DataLoader workers read."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import h5py


class ProcessHandles:
    """Read-only handles of `paths`, each opened on first use by the process that uses it: a
    forked worker never touches its parent's (h5py handles must not cross a fork), and a
    pickled copy carries none."""

    def __init__(self, paths: Sequence[Path | str], **options) -> None:
        self.paths = [str(p) for p in paths]
        self.options = options  # h5py.File keywords, e.g. rdcc_nbytes
        self._open: dict[int, h5py.File] = {}
        self._pid = os.getpid()

    def __getitem__(self, i: int) -> h5py.File:
        if os.getpid() != self._pid:  # a forked worker: forget the parent's handles
            self._open, self._pid = {}, os.getpid()
        if i not in self._open:
            self._open[i] = h5py.File(self.paths[i], "r", **self.options)
        return self._open[i]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_open": {}}

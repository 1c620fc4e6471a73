"""Atomic writes, the one way the project replaces a file: write a temporary file beside it,
then rename it into place, so a reader sees the old file or the new one, never half of one
(docs/ARCHITECTURE.md). A failure midway removes the temporary file and leaves the old file.

The temporary name is the final name plus ``TEMP_SUFFIX`` in the same folder (a rename never
crosses filesystems); a rerun that finds ``*.tmp`` files knows they are unfinished writes
(``legoeca generate`` removes them, docs/reference/shards.md).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

__all__ = ["TEMP_SUFFIX", "commit", "temp_path", "write_bytes", "write_text", "writing"]

TEMP_SUFFIX = ".tmp"


def temp_path(path: Path | str) -> Path:
    """The temporary name ``path`` is written under: same folder, name + ``TEMP_SUFFIX``."""
    path = Path(path)
    return path.with_name(path.name + TEMP_SUFFIX)


def commit(tmp: Path | str, path: Path | str, *, fsync: bool = False) -> None:
    """Rename the finished ``tmp`` onto ``path``; with ``fsync`` its bytes reach the disk
    first (a file; a folder is renamed as it is)."""
    if fsync and not Path(tmp).is_dir():
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
    os.replace(tmp, path)


def _remove(tmp: Path) -> None:
    if tmp.is_dir() and not tmp.is_symlink():
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def writing(path: Path | str, *, fsync: bool = False, mkdir: bool = False) -> Iterator[Path]:
    """Yield the temporary path to write ``path`` through; when the block ends without an
    exception it is renamed onto ``path`` (:func:`commit`), otherwise removed. ``mkdir``
    makes the folder (and its parents) first."""
    path = Path(path)
    if mkdir:
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        yield tmp
        commit(tmp, path, fsync=fsync)
    except BaseException:
        _remove(tmp)
        raise


def write_text(
    path: Path | str,
    text: str,
    *,
    fsync: bool = False,
    mkdir: bool = False,
) -> None:
    """Replace ``path`` with ``text`` (UTF-8) atomically."""
    with writing(path, fsync=fsync, mkdir=mkdir) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(
    path: Path | str,
    data: bytes,
    *,
    fsync: bool = False,
    mkdir: bool = False,
) -> None:
    """Replace ``path`` with ``data`` atomically."""
    with writing(path, fsync=fsync, mkdir=mkdir) as tmp:
        tmp.write_bytes(data)

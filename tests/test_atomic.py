"""legoeca.atomic, the one atomic write: success replaces the file, a failure midway leaves the
old file and no temporary file, and the temporary name is the one a rerun's cleanup finds."""

from __future__ import annotations

import os

import pytest

from legoeca import atomic


def test_success_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    atomic.write_text(path, "new ü")
    assert path.read_text(encoding="utf-8") == "new ü"
    atomic.write_bytes(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_a_failure_midway_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    with pytest.raises(RuntimeError, match="midway"), atomic.writing(path) as tmp:
        tmp.write_text("half")
        assert tmp.parent == path.parent and tmp.name == "a.json" + atomic.TEMP_SUFFIX
        raise RuntimeError("midway")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_a_failed_rename_removes_the_temporary(tmp_path):
    path = tmp_path / "taken"
    (path / "inside").mkdir(parents=True)  # a non-empty folder: a file cannot replace it
    with pytest.raises(OSError):
        atomic.write_text(path, "text")
    assert (path / "inside").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_a_folder_is_built_under_the_temporary_name_and_renamed(tmp_path):
    final = tmp_path / "steps"
    with atomic.writing(final) as tmp:
        tmp.mkdir()
        (tmp / "x.png").write_bytes(b"png")
    assert (final / "x.png").read_bytes() == b"png"
    with pytest.raises(KeyError), atomic.writing(tmp_path / "other") as tmp:
        (tmp / "sub").mkdir(parents=True)
        raise KeyError("stop")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["steps"]


def test_fsync_reaches_the_disk_before_the_rename(tmp_path, monkeypatch):
    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append("fsync"), real_fsync(fd)))
    monkeypatch.setattr(os, "replace", lambda a, b: (calls.append("replace"), real_replace(a, b)))
    atomic.write_text(tmp_path / "a", "x")
    assert calls == ["replace"]
    calls.clear()
    atomic.write_text(tmp_path / "a", "y", fsync=True)
    assert calls == ["fsync", "replace"] and (tmp_path / "a").read_text() == "y"


def test_mkdir_makes_the_folder_only_when_asked(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic.write_text(tmp_path / "new" / "a.txt", "x")
    atomic.write_text(tmp_path / "new" / "deeper" / "a.txt", "x", mkdir=True)
    assert (tmp_path / "new" / "deeper" / "a.txt").read_text() == "x"


def test_a_checkpoint_that_fails_midway_keeps_the_old_one(tmp_path):
    """A project writer through the helper: torch.save opens the temporary file, writes, then
    fails on an object it cannot pickle; the old checkpoint stays and no temporary file does."""
    from benchmark.scanet.checkpoint import save_checkpoint

    path = tmp_path / "last.pt"
    save_checkpoint(path, {"epoch": 1})
    old = path.read_bytes()
    with pytest.raises(Exception, match="pickle"):
        save_checkpoint(path, {"epoch": 2, "bad": lambda: None})
    assert path.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]

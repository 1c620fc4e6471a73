"""The shard writer: one HDF5 file of whole manuals, written under a temporary name and renamed
when complete, so a shard file that exists is a finished one.

Bytes are a function of the records alone (no timestamps, fixed library version bounds,
creation-ordered links and attributes), so the same seed gives byte-identical shards.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .. import atomic
from .schema import (
    GZIP_LEVEL,
    SCHEMA_VERSION,
    ManualRecord,
    pose_row,
    status_code,
)

LIBVER = ("v110", "v110")
STR = h5py.string_dtype("utf-8")
# rows per chunk of the small columns, sized to a 16-manual shard's tables
ROWS_PER_CHUNK = {
    "manuals": 16,
    "steps": 128,
    "step_parts": 256,
    "examples": 512,
    "example_parts": 1024,
}

# table -> column -> (dtype, compressed per row); row shapes come from the first rows written.
TABLES: dict[str, dict[str, tuple[object, bool]]] = {
    "manuals": {
        "index": ("i8", False),
        "seed": ("i8", False),
        "split": (STR, False),
        "json": (STR, False),
        "step_start": ("i8", False),
        "n_steps": ("i4", False),
    },
    "steps": {
        "manual_row": ("i4", False),
        "step": ("i4", False),
        "part_start": ("i8", False),
        "n_parts": ("i4", False),
        "example_start": ("i8", False),
        "n_examples": ("i4", False),
        "image": ("u1", True),
        "occupancy_before": ("u1", True),
    },
    "step_parts": {
        "step_row": ("i8", False),
        "part_id": (STR, False),
        "kind": (STR, False),
        "pose": ("f4", False),
        "color": ("i4", False),
    },
    "examples": {
        "manual_row": ("i4", False),
        "step_row": ("i8", False),
        "step": ("i4", False),
        "example": ("i4", False),
        "copy": ("i4", False),
        "noise_model": (STR, False),
        "noise_sigma": ("f8", False),
        "noise_mean": ("f8", False),
        "all_correct": ("u1", False),
        "part_start": ("i8", False),
        "n_parts": ("i4", False),
        "render": ("u1", True),
        "occupancy_after": ("u1", True),
    },
    "example_parts": {
        "example_row": ("i8", False),
        "truth_index": ("i4", False),
        "part_id": (STR, False),
        "kind": (STR, False),
        "color": ("i4", False),
        "predicted": ("f4", False),
        "correct": ("f4", False),
        "status": ("i1", False),
        "image": ("u1", True),
    },
}


@dataclass(frozen=True)
class ShardInfo:
    """What the manifest records of a finished shard."""

    file: str
    manuals: int
    steps: int
    examples: int
    sha256: str


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def create_table_file(path: Path | str) -> h5py.File:
    """A new HDF5 file at `path`, open for writing, with the shards' settings (fixed library
    version bounds, creation-ordered links and attributes), so its bytes are a function of
    what is written into it: fill its groups (tables) with `append_rows`. Shards and a model's
    files of prepared tensors (SCANet's cache) are made this one way (docs/reference/shards.md)."""
    return h5py.File(path, "w", libver=LIBVER, track_order=True)


def append_rows(
    group: h5py.Group, name: str, data: np.ndarray, start: int, compressed: bool, chunk_rows: int
) -> None:
    """Write `data` as rows `start`.. of column `name` of `group` (a table of a
    `create_table_file` file), made on first use with the row shape of `data`: resizable, one
    row per gzip chunk when `compressed` (an image read alone decodes alone), else
    `chunk_rows` rows per chunk; no timestamps, flushed at once."""
    if name not in group:
        row_shape = data.shape[1:]
        group.create_dataset(
            name,
            shape=(0, *row_shape),
            maxshape=(None, *row_shape),
            dtype=data.dtype if data.dtype != object else STR,
            chunks=(1, *row_shape) if compressed else (chunk_rows, *row_shape),
            compression="gzip" if compressed else None,
            compression_opts=GZIP_LEVEL if compressed else None,
            track_times=False,
        )
    ds = group[name]
    if ds.shape[1:] != data.shape[1:]:
        raise ValueError(
            f"{group.name}/{name}: row shape {data.shape[1:]} differs from {ds.shape[1:]}"
        )
    n = len(data)
    ds.resize(start + n, axis=0)
    ds[start : start + n] = data
    # write the chunks now: if they waited for the handle's close, whatever keeps a handle
    # alive a little longer (a profiler sampling frames, as Dask workers do) would move them
    # in the file and change the bytes
    ds.flush()


class ShardWriter:
    """Appends manuals to a new shard; `close()` finishes it atomically and returns its info.

    Use as a context manager: an exception inside the block removes the temporary file.
    """

    def __init__(self, path: Path, attrs: dict | None = None) -> None:
        self.path = Path(path)
        self.tmp = atomic.temp_path(self.path)  # a rerun removes it (docs/reference/shards.md)
        self.file = create_table_file(self.tmp)
        self.file.attrs["schema_version"] = SCHEMA_VERSION
        for k, v in (attrs or {}).items():
            self.file.attrs[k] = v
        self.rows = dict.fromkeys(TABLES, 0)
        for table in TABLES:
            self.file.create_group(table, track_order=True)

    # ------------------------------------------------------------------ appending
    def _append(self, table: str, columns: dict[str, list]) -> None:
        """Append rows (one list per column, all the same length) to a table."""
        n = len(next(iter(columns.values())))
        if n == 0:
            return
        group = self.file[table]
        start = self.rows[table]
        for name, (dtype, compressed) in TABLES[table].items():
            values = columns[name]
            if len(values) != n:
                raise ValueError(f"{table}.{name}: {len(values)} rows, expected {n}")
            data = np.array(values, dtype=object) if dtype is STR else np.asarray(values, dtype)
            append_rows(group, name, data, start, compressed, ROWS_PER_CHUNK[table])
        self.rows[table] = start + n

    def add_manual(self, rec: ManualRecord) -> None:
        """Append one manual with all its steps, parts and examples."""
        t = {name: {c: [] for c in cols} for name, cols in TABLES.items()}
        manual_row = self.rows["manuals"]
        step_row = self.rows["steps"]
        part_row = self.rows["step_parts"]
        ex_row = self.rows["examples"]
        ex_part_row = self.rows["example_parts"]
        t["manuals"].update(
            index=[rec.index],
            seed=[rec.seed],
            split=[rec.split],
            json=[rec.manual_json],
            step_start=[step_row],
            n_steps=[len(rec.steps)],
        )
        for s in rec.steps:
            st = t["steps"]
            st["manual_row"].append(manual_row)
            st["step"].append(s.step)
            st["part_start"].append(part_row)
            st["n_parts"].append(len(s.parts))
            st["example_start"].append(ex_row)
            st["n_examples"].append(len(s.examples))
            st["image"].append(s.image)
            st["occupancy_before"].append(s.occupancy_before)
            for p, kind in zip(s.parts, s.kinds, strict=True):
                sp = t["step_parts"]
                sp["step_row"].append(step_row)
                sp["part_id"].append(p.part_id)
                sp["kind"].append(kind)
                sp["pose"].append(pose_row(p.pose))
                sp["color"].append(p.color)
                part_row += 1
            for e, ex in enumerate(s.examples):
                et = t["examples"]
                et["manual_row"].append(manual_row)
                et["step_row"].append(step_row)
                et["step"].append(s.step)
                et["example"].append(e)
                et["copy"].append(ex.copy)
                et["noise_model"].append(str(ex.noise["model"]))
                et["noise_sigma"].append(float(ex.noise["sigma"]))
                et["noise_mean"].append(float(ex.noise["mean"]))
                et["all_correct"].append(int(ex.all_correct))
                et["part_start"].append(ex_part_row)
                et["n_parts"].append(len(ex.parts))
                et["render"].append(ex.render)
                et["occupancy_after"].append(ex.occupancy_after)
                for p in ex.parts:
                    ep = t["example_parts"]
                    ep["example_row"].append(ex_row)
                    ep["truth_index"].append(p.truth_index)
                    ep["part_id"].append(p.part_id)
                    ep["kind"].append(p.kind)
                    ep["color"].append(p.color)
                    ep["predicted"].append(pose_row(p.predicted))
                    ep["correct"].append(pose_row(p.correct))
                    ep["status"].append(status_code(p.status))
                    ep["image"].append(p.image)
                    ex_part_row += 1
                ex_row += 1
            step_row += 1
        for name in TABLES:  # parents first is not required: rows are precomputed above
            self._append(name, t[name])

    # ------------------------------------------------------------------ finishing
    def close(self) -> ShardInfo:
        """Finish the file, flush it to disk, rename it into place; return its manifest entry."""
        a = self.file.attrs
        a["manuals"] = self.rows["manuals"]
        a["steps"] = self.rows["steps"]
        a["examples"] = self.rows["examples"]
        self.file.close()
        digest = sha256_file(self.tmp)
        atomic.commit(self.tmp, self.path, fsync=True)
        return ShardInfo(
            self.path.name, self.rows["manuals"], self.rows["steps"], self.rows["examples"], digest
        )

    def abort(self) -> None:
        """Drop the unfinished file."""
        try:
            self.file.close()
        finally:
            self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

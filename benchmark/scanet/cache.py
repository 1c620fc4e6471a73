"""SCANet's prepared examples on disk (docs/models/scanet.md, "Prepared examples"): made once per
dataset and config, one cache file per dataset shard, in parallel through the project's
executors, and read back one example at a time (memory stays flat however large the data).

A cache folder holds `cache.json` and one HDF5 file per dataset shard (same name). It is tied
to the config keys that shape the inputs (`INPUT_KEYS`) and to `CACHE_VERSION`: a folder made
for other ones is refused in one line. Each cache file records the sha256 of the dataset shard
it was made from, and `cache.json` the dataset's manifest sha256: a cache file whose dataset
shard changed is remade, never used. Files are written under a temporary name and renamed
when complete, and `cache.json` is rewritten after each one, so a killed run resumes and ends
with the same bytes as a run that was never stopped.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from benchmark.errors import BenchError
from legoeca import atomic
from legoeca.assembly import Assembly
from legoeca.errors import UserError
from legoeca.executors import ExecutorConfig, open_executor
from legoeca.parts import default_catalog
from legoeca.shards import (
    ProcessHandles,
    append_rows,
    create_table_file,
    read_manifest,
    sha256_file,
    shard_examples,
    shard_manual_entries,
)

from .config import ScanetConfig
from .data import PER_PART, PER_SEAT, PartTable, pixel_index, prepare_stored

CACHE_FORMAT = "legoeca-scanet-cache"
CACHE_VERSION = 2  # 2: seat_target is the true pose's row for rotation-only errors too
CACHE_JSON = "cache.json"
#: the config keys that shape a prepared example; any other key may change between runs
INPUT_KEYS = ("image_size", "crop_size", "voxel_pool", "project_stride", "max_seats", "colour_blur")
SPLITS = ("train", "val")  # what training reads; test examples are never prepared
PER_EXAMPLE = ("manual_image", "render", "shape_before", "shape_after")
# stored dtype of each prepared tensor where it is narrower than the tensor's own (exact)
NARROW = {
    "seats": np.int16,
    "seat_same": np.uint8,
    "shape_before": np.uint8,
    "shape_after": np.uint8,
}
COMPRESSED = {"manual_image", "render", "shape_before", "shape_after", "crops", "pixel_index"}
CHUNK_ROWS = {"examples": 256, "parts": 1024, "seats": 8192, "manuals": 16}


def input_config(config: ScanetConfig) -> dict:
    """The config values a prepared example depends on."""
    return {k: getattr(config, k) for k in INPUT_KEYS}


def cache_tag(config: ScanetConfig) -> str:
    """A short name for the inputs of `config` (the default cache folder's name)."""
    text = json.dumps({"version": CACHE_VERSION, **input_config(config)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def default_cache_dir(data: Path, config: ScanetConfig) -> Path:
    """`DATA/scanet-cache/TAG`: beside the shards, one folder per input config."""
    return Path(data) / "scanet-cache" / cache_tag(config)


@dataclass(frozen=True)
class CacheSummary:
    """What a prepare call left: the folder, examples per split, how many files it made."""

    folder: Path
    examples: dict[str, int]
    made: int
    kept: int


# ---------------------------------------------------------------------- preparing
def prepare_cache(
    data: Path,
    config: ScanetConfig,
    cache_dir: Path | None = None,
    executor: ExecutorConfig | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> CacheSummary:
    """Make (or finish, or bring up to date) the cache of dataset `data` for `config`."""
    from tqdm import tqdm

    data = Path(data).resolve()
    folder = Path(cache_dir if cache_dir is not None else default_cache_dir(data, config))
    folder = folder.resolve()
    try:
        manifest = read_manifest(data)
    except UserError as exc:
        raise BenchError(f"--data {data}: {exc}") from None
    manifest_sha = sha256_file(data / "manifest.json")
    wanted = {s.file: s.sha256 for s in manifest.shards}
    index = _read_index(folder, config)
    kept = {
        name: e
        for name, e in index["shards"].items()
        if wanted.get(name) == e["data_sha256"]
        and (folder / name).is_file()
        and sha256_file(folder / name) == e["sha256"]
    }
    stale = sorted(n for n in index["shards"] if n in wanted and n not in kept)
    gone = sorted(n for n in index["shards"] if n not in wanted)
    if stale and log:
        log(f"{folder}: remaking {len(stale)} cache files whose shard changed or is damaged")
    if gone and log:
        log(f"{folder}: dropping {len(gone)} cache files of shards the dataset no longer has")
    folder.mkdir(parents=True, exist_ok=True)
    for path in [*folder.glob("*" + atomic.TEMP_SUFFIX), *(folder / n for n in gone)]:
        path.unlink(missing_ok=True)
    index = {**index, "dataset": {"folder": str(data), "manifest_sha256": manifest_sha}}
    index["shards"] = dict(sorted(kept.items()))
    _write_index(folder, index)
    todo = sorted(n for n in wanted if n not in kept)
    cfg = config.to_dict()
    tasks = [(cfg, str(data / n), wanted[n], str(folder / n)) for n in todo]
    names = [f"cache of {n}" for n in todo]
    bar = tqdm(
        total=len(todo),
        desc="prepare",
        unit="shard",
        disable=not (progress and todo),
        file=sys.stderr,
        dynamic_ncols=True,
    )
    if todo:
        with open_executor(executor or ExecutorConfig()) as pool:
            for i, entry in pool.map_unordered(prepare_shard, tasks, names, (BenchError,), log):
                index["shards"][todo[i]] = entry
                index["shards"] = dict(sorted(index["shards"].items()))
                _write_index(folder, index)
                bar.update(1)
    bar.close()
    counts = dict.fromkeys(SPLITS, 0)
    for entry in index["shards"].values():
        for split in SPLITS:
            counts[split] += entry["examples"][split]
    return CacheSummary(folder, counts, len(todo), len(kept))


def _read_index(folder: Path, config: ScanetConfig) -> dict:
    """The folder's cache.json (a fresh one where there is none); a cache of another format,
    version or input config is a one-line BenchError."""
    fresh = {
        "format": CACHE_FORMAT,
        "version": CACHE_VERSION,
        "inputs": input_config(config),
        "dataset": {},
        "shards": {},
    }
    path = folder / CACHE_JSON
    if not path.is_file():
        if folder.is_dir() and any(folder.iterdir()):
            raise BenchError(
                f"--cache {folder}: not a SCANet cache (no {CACHE_JSON}) and not empty"
            )
        return fresh
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise BenchError(f"{path}: unreadable ({exc})") from None
    if not isinstance(index, dict) or index.get("format") != CACHE_FORMAT:
        raise BenchError(f"{path}: not a SCANet cache")
    if index.get("version") != CACHE_VERSION:
        raise BenchError(
            f"{path}: cache version {index.get('version')}, expected {CACHE_VERSION}; "
            "delete the folder to remake it"
        )
    mine = input_config(config)
    diff = sorted(k for k in mine if index.get("inputs", {}).get(k) != mine[k])
    if diff:
        raise BenchError(
            f"{path}: prepared for another config ({', '.join(diff)} differ); use another "
            "--cache folder or delete this one"
        )
    return index


def _write_index(folder: Path, index: dict) -> None:
    atomic.write_text(folder / CACHE_JSON, json.dumps(index, indent=1, sort_keys=True) + "\n")


def prepare_shard(config: dict, shard: str, shard_sha256: str, out: str) -> dict:
    """Prepare the train and val examples of one dataset shard into cache file `out` (a pure
    function of the shard and the config); return its cache.json entry. The true shape before
    each step is built once per manual, step by step."""
    cfg = ScanetConfig.from_dict(config)
    table = PartTable(default_catalog(), cfg.part_pool)
    path, out_path = Path(shard), Path(out)
    if sha256_file(path) != shard_sha256:
        raise BenchError(f"{path}: sha256 differs from the manifest's (run `legoeca validate`)")
    tmp = atomic.temp_path(out_path)
    manuals = {e.index: e for e in shard_manual_entries(path)}
    rows = {"examples": 0, "parts": 0, "seats": 0, "manuals": 0}
    counts = dict.fromkeys(SPLITS, 0)
    manual_row: dict[int, int] = {}
    shape: tuple[int, int, Assembly] | None = None  # (manual, step, shape before that step)
    try:
        with create_table_file(tmp) as f:
            f.attrs["format"] = CACHE_FORMAT
            f.attrs["version"] = CACHE_VERSION
            f.attrs["inputs"] = json.dumps(input_config(cfg), sort_keys=True)
            f.attrs["data_shard"] = path.name
            f.attrs["data_sha256"] = shard_sha256
            for table_name in rows:
                f.create_group(table_name, track_order=True)
            for ex in shard_examples(path):
                if ex.split not in SPLITS:
                    continue
                entry = manuals[ex.manual_index]
                if ex.manual_index not in manual_row:
                    manual_row[ex.manual_index] = rows["manuals"]
                    pixels = pixel_index(entry.manual.camera, cfg).astype(np.int32)
                    _append(
                        f, rows, "manuals", {"index": [ex.manual_index], "pixel_index": [pixels]}
                    )
                shape = _shape_before(shape, entry.manual, ex.manual_index, ex.step, table)
                item = prepare_stored(
                    cfg,
                    table,
                    ex,
                    entry.manual.camera,
                    shape[2],
                    torch.zeros(0, dtype=torch.int64),  # stored once per manual
                )
                _append_item(f, rows, item, manual_row[ex.manual_index], ex)
                counts[ex.split] += 1
            f.attrs["examples"] = rows["examples"]
        digest = sha256_file(tmp)
        atomic.commit(tmp, out_path, fsync=True)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return {"data_sha256": shard_sha256, "sha256": digest, "examples": counts}


def _shape_before(
    shape: tuple[int, int, Assembly] | None, manual, index: int, step: int, table: PartTable
) -> tuple[int, int, Assembly]:
    """The true shape before `step` of manual `index`, grown from the last one asked for when
    it is the same manual at an earlier or equal step (examples come in step order)."""
    if shape is None or shape[0] != index or shape[1] > step:
        shape = (index, 0, Assembly(table.catalog))
    _, at, assembly = shape
    for k in range(at, step):
        for p in manual.steps[k].parts:
            assembly.add(p, check=False)
    return index, step, assembly


def _append(f: h5py.File, rows: dict, table: str, columns: dict[str, list]) -> None:
    n = len(next(iter(columns.values())))
    for name, values in columns.items():
        data = np.asarray(values)
        if name in NARROW:
            data = data.astype(NARROW[name])
        append_rows(f[table], name, data, rows[table], name in COMPRESSED, CHUNK_ROWS[table])
    rows[table] += n


def _append_item(f: h5py.File, rows: dict, item: dict, manual_row: int, ex) -> None:
    """One prepared example as rows of the examples, parts and seats tables."""
    counts = item["seat_mask"].sum(1).numpy()
    n_parts = len(item["part_type"])
    _append(
        f,
        rows,
        "examples",
        {
            **{k: [item[k].numpy()] for k in PER_EXAMPLE},
            "manual_row": [manual_row],
            "split": [SPLITS.index(ex.split)],
            "source": [[ex.manual_index, ex.step, ex.example]],
            "part_start": [rows["parts"]],
            "n_parts": [n_parts],
            "seat_width": [item["seats"].shape[1]],
        },
    )
    starts = rows["seats"] + np.concatenate([[0], np.cumsum(counts)[:-1]])
    _append(
        f,
        rows,
        "parts",
        {
            **{k: item[k].numpy() for k in PER_PART},
            "seat_start": starts,
            "n_seats": counts,
        },
    )
    mask = item["seat_mask"].numpy()
    _append(f, rows, "seats", {k: item[k].numpy()[mask] for k in PER_SEAT if k != "seat_mask"})


# ---------------------------------------------------------------------- reading
class CachedExamples(Dataset):
    """One split of a prepared cache as SCANet's example dicts, equal to `data.prepare`'s.

    HDF5 handles open lazily, per process (a DataLoader worker never inherits its parent's),
    with a small chunk cache, so memory does not grow with the dataset."""

    def __init__(self, folder: Path, split: str) -> None:
        if split not in SPLITS:
            raise BenchError(f"split {split!r}: a cache holds {', '.join(SPLITS)}")
        self.folder = Path(folder)
        index = json.loads((self.folder / CACHE_JSON).read_text())
        self.files = sorted(index["shards"])
        code = SPLITS.index(split)
        rows = []
        for i, name in enumerate(self.files):
            with h5py.File(self.folder / name, "r") as f:
                if "split" not in f["examples"]:
                    continue
                keep = np.flatnonzero(f["examples"]["split"][:] == code)
                rows.append(np.stack([np.full(len(keep), i), keep], axis=1))
        self.index = np.concatenate(rows) if rows else np.zeros((0, 2), np.int64)
        self._files = ProcessHandles([self.folder / n for n in self.files], rdcc_nbytes=1 << 18)

    def __len__(self) -> int:
        return len(self.index)

    def source(self, k: int) -> tuple[int, int, int]:
        """(manual index, step, example number) of example k in its dataset."""
        shard, row = (int(v) for v in self.index[k])
        return tuple(int(v) for v in self._files[shard]["examples"]["source"][row])

    def __getitem__(self, k: int) -> dict:
        shard, row = (int(v) for v in self.index[k])
        f = self._files[shard]
        ex, parts, seats = f["examples"], f["parts"], f["seats"]
        item = {key: torch.from_numpy(ex[key][row]) for key in PER_EXAMPLE}
        for key in ("shape_before", "shape_after"):
            item[key] = item[key].bool()
        pixels = f["manuals"]["pixel_index"][int(ex["manual_row"][row])]
        item["pixel_index"] = torch.from_numpy(pixels.astype(np.int64))
        a = int(ex["part_start"][row])
        b = a + int(ex["n_parts"][row])
        for key in PER_PART:
            item[key] = torch.from_numpy(parts[key][a:b])
        width = int(ex["seat_width"][row])
        start, count = parts["seat_start"][a:b], parts["n_seats"][a:b]
        lo, hi = (int(start[0]), int(start[-1] + count[-1])) if b > a else (0, 0)
        flat = {key: seats[key][lo:hi] for key in PER_SEAT if key != "seat_mask"}
        mask = np.arange(width)[None, :] < count[:, None]
        item["seat_mask"] = torch.from_numpy(mask)
        for key, values in flat.items():
            dtype = np.int64 if key in NARROW else values.dtype
            full = np.zeros((b - a, width, *values.shape[1:]), dtype)
            full[mask] = values
            item[key] = torch.from_numpy(full)
        return item

    def status_counts(self, classes: int) -> np.ndarray:
        """The split's parts per true status (classes,), read from the parts tables alone
        (what a class-weighted status loss weighs, `loss.status_weights`)."""
        counts = np.zeros(classes, np.int64)
        for shard in np.unique(self.index[:, 0]):
            f = self._files[int(shard)]
            rows = self.index[self.index[:, 0] == shard, 1]
            start, n = f["examples"]["part_start"][:], f["examples"]["n_parts"][:]
            status = f["parts"]["status"][:]
            for row in rows:
                a = int(start[row])
                counts += np.bincount(status[a : a + int(n[row])], minlength=classes)[:classes]
        return counts

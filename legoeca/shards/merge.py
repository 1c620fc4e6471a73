"""`legoeca merge OUT DIR…`: join the parts of a job array into the dataset one run makes.

Each part is a folder written by `legoeca generate --shard-index I --shard-count K`. The merge
checks that every part was made with the same content config, seed and legoeca version, that
every shard is intact (sha256, schema, counts; the file's own shard index, seed and config),
that no shard is in two parts and that none is missing; then it hard-links (or, across
filesystems, copies) the shards into OUT and writes the joined manifest last. The result is
byte-for-byte what a single run writes (docs/guide/cluster.md).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

import h5py

from .. import atomic
from ..card import write_card
from ..configdiff import differing_keys
from ..errors import UserError
from ..genconfig import content_config
from .manifest import Manifest, ShardEntry, read_manifest
from .schema import MANIFEST, SCHEMA_VERSION
from .validate import check_shard


def _check_same_run(first: tuple[Path, Manifest], other: tuple[Path, Manifest]) -> None:
    """UserError naming both parts unless they belong to one run (config, seed, versions)."""
    (p0, m0), (p, m) = first, other
    if m.schema_version != SCHEMA_VERSION:
        raise UserError(
            f"{p}: schema version {m.schema_version}, this legoeca writes {SCHEMA_VERSION}"
        )
    if m.seed != m0.seed:
        raise UserError(f"{p} was made with seed {m.seed}, {p0} with seed {m0.seed}")
    diff = differing_keys(content_config(m0.config), content_config(m.config))
    if diff:
        raise UserError(f"{p} was made with another config than {p0} ({', '.join(diff)} differ)")
    if m.shards_total != m0.shards_total:
        raise UserError(f"{p} plans {m.shards_total} shards, {p0} plans {m0.shards_total}")
    if m.legoeca_version != m0.legoeca_version:
        raise UserError(
            f"{p} was made by legoeca {m.legoeca_version}, {p0} by {m0.legoeca_version}"
        )


def _check_file_attrs(part: Path, entry: ShardEntry, manifest: Manifest) -> None:
    """UserError unless the shard file says it is this shard of this run."""
    path = part / entry.file
    with h5py.File(path, "r") as f:
        shard, seed = int(f.attrs["shard"]), int(f.attrs["seed"])
        config = json.loads(f.attrs["config"])
    if shard != entry.index or seed != manifest.seed or config != content_config(manifest.config):
        raise UserError(
            f"{path}: the file holds shard {shard} of seed {seed}, not shard {entry.index} of "
            f"this run (seed {manifest.seed}) with its config"
        )


def _place(src: Path, dst: Path) -> None:
    """Hard-link `src` at `dst` (a copy across filesystems), replacing `dst` atomically."""
    with atomic.writing(dst) as tmp:
        tmp.unlink(missing_ok=True)
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)


def merge_parts(out: Path | str, parts: Sequence[Path | str]) -> Manifest:
    """Check the parts and join them into `out`; return the joined manifest. UserError (naming
    the part, shard or setting) on a part of another run, a damaged, overlapping or missing
    shard, or an `out` that already holds a dataset."""
    out = Path(out)
    folders = [Path(p) for p in parts]
    if not folders:
        raise UserError("merge needs at least one part folder")
    resolved = [p.resolve() for p in folders]
    if out.resolve() in resolved:
        raise UserError(f"{out}: the output folder cannot be one of the parts")
    if len(set(resolved)) != len(resolved):
        raise UserError("a part folder is given twice")
    if (out / MANIFEST).exists():
        raise UserError(f"{out} already holds a dataset; merge into a new folder")
    manifests = [(p, read_manifest(p)) for p in folders]
    for other in manifests:
        _check_same_run(manifests[0], other)
    owner: dict[int, Path] = {}
    entries: list[tuple[Path, ShardEntry]] = []
    for part, manifest in manifests:
        for entry in manifest.shards:
            if entry.index in owner:
                raise UserError(
                    f"shard {entry.index} is in two parts: {owner[entry.index]}, {part}"
                )
            owner[entry.index] = part
            check_shard(part, entry)
            _check_file_attrs(part, entry, manifest)
            entries.append((part, entry))
    first = manifests[0][1]
    missing = sorted(set(range(first.shards_total)) - set(owner))
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (", …" if len(missing) > 10 else "")
        raise UserError(
            f"shards {shown} ({len(missing)} of {first.shards_total}) are in no part; "
            "finish the job that makes them (rerun it) and merge again"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        for part, entry in entries:
            _place(part / entry.file, out / entry.file)
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
    merged = Manifest(
        config=first.config,
        seed=first.seed,
        shards_total=first.shards_total,
        shards=sorted((e for _, e in entries), key=lambda e: e.index),
        schema_version=first.schema_version,
        legoeca_version=first.legoeca_version,
    )
    merged.write(out)
    write_card(out, merged)
    return merged

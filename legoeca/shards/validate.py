"""Check a dataset folder against its manifest: every shard present, intact and as counted."""

from __future__ import annotations

from pathlib import Path

import h5py

from ..errors import UserError
from .manifest import Manifest, ShardEntry, read_manifest
from .schema import READABLE_VERSIONS, SCHEMA_VERSION
from .writer import sha256_file


def check_shard(folder: Path | str, entry: ShardEntry, version: int = SCHEMA_VERSION) -> None:
    """UserError naming the shard unless it is present, intact (sha256), of schema `version`
    (its manifest's) and holds the counts the manifest gives."""
    path = Path(folder) / entry.file
    if not path.is_file():
        raise UserError(f"{path}: missing")
    digest = sha256_file(path)
    if digest != entry.sha256:
        raise UserError(
            f"{path}: sha256 {digest[:12]}… does not match the manifest's "
            f"{entry.sha256[:12]}… (truncated or modified)"
        )
    try:
        with h5py.File(path, "r") as f:
            got = {
                k: int(f.attrs.get(k, -1))
                for k in ("schema_version", "manuals", "steps", "examples")
            }
            rows = {
                "manuals": len(f["manuals"]["index"]),
                "steps": len(f["steps"]["step"]),
                "examples": len(f["examples"]["step"]),
            }
    except (OSError, KeyError) as exc:
        raise UserError(f"{path}: unreadable HDF5 ({exc})") from None
    if got["schema_version"] != version:
        raise UserError(f"{path}: schema version {got['schema_version']}, expected {version}")
    for key in ("manuals", "steps", "examples"):
        want = getattr(entry, key)
        if got[key] != want or rows[key] != want:
            raise UserError(f"{path}: {rows[key]} {key} stored, manifest says {want}")


def validate(folder: Path | str) -> Manifest:
    """Return the manifest if every shard matches it; otherwise UserError naming the first bad
    shard and what is wrong (missing, checksum, schema version, counts, or an incomplete run)."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    if manifest.schema_version not in READABLE_VERSIONS:
        raise UserError(
            f"{folder}: manifest schema version {manifest.schema_version}, this "
            f"legoeca reads {', '.join(map(str, READABLE_VERSIONS))}"
        )
    for entry in sorted(manifest.shards, key=lambda s: s.index):
        check_shard(folder, entry, manifest.schema_version)
    if not manifest.complete:
        raise UserError(
            f"{folder}: incomplete run, {len(manifest.shards)} of "
            f"{manifest.shards_total} shards (rerun `legoeca generate` to resume)"
        )
    return manifest

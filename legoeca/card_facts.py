"""What a dataset card states, gathered from the manifest and the shards' small count columns only
(docs/reference/shards.md, "Dataset card"): the content digest, the totals, the per-split counts,
every column's stored type, the `stats --card` summary and the publication date. The card's file
names are here too. `legoeca.card_render` turns the facts into README.md and Croissant.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import h5py

from .errors import UserError
from .genconfig import content_config, generate_command
from .seeds import SPLITS
from .shards.manifest import Manifest

README = "README.md"
CROISSANT = "croissant.json"
CARD_DIR = "card"  # figures and stats.json added by `legoeca stats --card`
STATS = "stats.json"
FIGURES = ("fig3a.png", "fig3b.png", "fig3c.png")

# (table, column, Croissant data type, meaning): every column of a shard (docs/reference/shards.md)
SCHEMA: tuple[tuple[str, str, str, str], ...] = (
    ("manuals", "index", "sc:Integer", "manual index in the dataset"),
    ("manuals", "seed", "sc:Integer", "manual seed (the manual is a pure function of it)"),
    ("manuals", "split", "sc:Text", "train, val or test (by manual, from its seed)"),
    ("manuals", "json", "sc:Text", "the manual as JSON: steps, true placements, camera, config"),
    ("manuals", "step_start", "sc:Integer", "first row of the manual's steps"),
    ("manuals", "n_steps", "sc:Integer", "number of steps"),
    ("steps", "manual_row", "sc:Integer", "row of the step's manual"),
    ("steps", "step", "sc:Integer", "0-based step index in the manual"),
    ("steps", "image", "sc:ImageObject", "clean manual image: the model after the step, HxWx3"),
    ("steps", "occupancy_before", "sc:Integer", "packed bits of the 130^3 true shape before"),
    ("steps", "part_start", "sc:Integer", "first row of the step's parts list"),
    ("steps", "n_parts", "sc:Integer", "parts the step adds"),
    ("steps", "example_start", "sc:Integer", "first row of the step's examples"),
    ("steps", "n_examples", "sc:Integer", "kept assembler answers of the step"),
    ("step_parts", "step_row", "sc:Integer", "row of the part's step"),
    ("step_parts", "part_id", "sc:Text", "LDraw part id"),
    ("step_parts", "kind", "sc:Text", "part kind (brick, plate, ...)"),
    ("step_parts", "pose", "sc:Float", "true pose (x, y, z, yaw): studs, plates, quarter turns"),
    ("step_parts", "color", "sc:Integer", "LDraw colour code"),
    ("examples", "manual_row", "sc:Integer", "row of the example's manual"),
    ("examples", "step_row", "sc:Integer", "row of the example's step"),
    ("examples", "step", "sc:Integer", "step index in the manual"),
    ("examples", "example", "sc:Integer", "index among the step's kept answers"),
    ("examples", "copy", "sc:Integer", "the noisy copy of the step image it came from"),
    ("examples", "noise_model", "sc:Text", "noise model of that copy"),
    ("examples", "noise_sigma", "sc:Float", "noise sigma, 0..255 units"),
    ("examples", "noise_mean", "sc:Float", "noise mean, 0..255 units"),
    ("examples", "all_correct", "sc:Boolean", "1 if every part is correct"),
    ("examples", "render", "sc:ImageObject", "the erroneous assembly: true history + predicted"),
    ("examples", "occupancy_after", "sc:Integer", "packed bits of that erroneous shape"),
    ("examples", "part_start", "sc:Integer", "first row of the example's parts"),
    ("examples", "n_parts", "sc:Integer", "number of parts"),
    ("example_parts", "example_row", "sc:Integer", "row of the part's example"),
    ("example_parts", "part_id", "sc:Text", "the listed part the pose was asked for"),
    ("example_parts", "kind", "sc:Text", "its kind"),
    ("example_parts", "color", "sc:Integer", "its LDraw colour code"),
    ("example_parts", "predicted", "sc:Float", "the assembler's pose (x, y, z, yaw)"),
    ("example_parts", "correct", "sc:Float", "the matched true pose (x, y, z, yaw)"),
    ("example_parts", "truth_index", "sc:Integer", "the step part it was matched to"),
    ("example_parts", "status", "sc:Integer", "0 correct, 1 position, 2 rotation, 3 both"),
    ("example_parts", "image", "sc:ImageObject", "the part alone at its predicted pose, crop"),
)


def content_digest(manifest: Manifest) -> str:
    """sha256 of the manifest's content: its JSON without the run-only settings, canonical
    (sorted keys, no spaces). It names the manifest in the card without depending on how many
    workers made the data (manifest.json itself records ``workers``)."""
    d = manifest.to_dict()
    d["config"] = content_config(d["config"])
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def split_counts(folder: Path, manifest: Manifest) -> dict[str, dict[str, int]]:
    """Manuals, steps and examples per split, from the shards' small count columns."""
    out = {s: {"manuals": 0, "steps": 0, "examples": 0} for s in SPLITS}
    for entry in sorted(manifest.shards, key=lambda e: e.index):
        path = Path(folder) / entry.file
        try:
            with h5py.File(path, "r") as f:
                splits = [
                    s.decode() if isinstance(s, bytes) else str(s) for s in f["manuals/split"]
                ]
                starts, counts = f["manuals/step_start"][:], f["manuals/n_steps"][:]
                per_step = f["steps/n_examples"][:]
        except (OSError, KeyError) as exc:
            raise UserError(f"{path}: unreadable HDF5 ({exc})") from None
        for split, start, n in zip(splits, starts, counts, strict=True):
            c = out[split]
            c["manuals"] += 1
            c["steps"] += int(n)
            c["examples"] += int(per_step[int(start) : int(start) + int(n)].sum())
    return out


def column_types(folder: Path, manifest: Manifest) -> dict[str, str]:
    """``table/column`` -> its stored type and per-row shape, read from the first shard."""
    first = min(manifest.shards, key=lambda e: e.index, default=None)
    if first is None:
        return {}
    out = {}
    with h5py.File(Path(folder) / first.file, "r") as f:
        for table, column, _, _ in SCHEMA:
            d = f[table][column]
            kind = "str" if h5py.check_string_dtype(d.dtype) else str(d.dtype)
            shape = d.shape[1:]
            out[f"{table}/{column}"] = kind + (f" {shape}" if shape else "")
    return out


def _read_stats(folder: Path, digest: str) -> dict | None:
    """``card/stats.json`` when it was computed on this manifest's content."""
    try:
        stats = json.loads((Path(folder) / CARD_DIR / STATS).read_text())
    except (OSError, ValueError):
        return None
    return stats if stats.get("manifest_content_sha256") == digest else None


def _published(folder: Path, digest: str) -> str:
    """The card's date: SOURCE_DATE_EPOCH's day when set; else the date an earlier card of the
    same content gave (so a resume, merge or `stats --card` keeps it); else today (UTC)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch and epoch.isdigit():
        return time.strftime("%Y-%m-%d", time.gmtime(int(epoch)))
    try:
        old = json.loads((Path(folder) / CROISSANT).read_text())
        if old.get("legoeca:manifestContentSha256") == digest and old.get("datePublished"):
            return str(old["datePublished"])
    except (OSError, ValueError, AttributeError):
        pass
    return time.strftime("%Y-%m-%d", time.gmtime())


def card_facts(folder: Path | str, manifest: Manifest) -> dict:
    """Everything the card states, from the manifest and the shards' count columns."""
    folder = Path(folder)
    digest = content_digest(manifest)
    statuses: dict[str, int] = {}
    for e in manifest.shards:
        for k, v in e.statuses.items():
            statuses[k] = statuses.get(k, 0) + v
    return {
        "digest": digest,
        "config": content_config(manifest.config),
        "seed": manifest.seed,
        "legoeca_version": manifest.legoeca_version,
        "schema_version": manifest.schema_version,
        "command": generate_command(manifest.config),
        "shards": [(e.file, e.sha256) for e in sorted(manifest.shards, key=lambda e: e.index)],
        "totals": {
            "manuals": sum(e.manuals for e in manifest.shards),
            "steps": sum(e.steps for e in manifest.shards),
            "examples": manifest.examples,
            "all_correct": sum(e.all_correct for e in manifest.shards),
        },
        "statuses": statuses,
        "splits": split_counts(folder, manifest),
        "types": column_types(folder, manifest),
        "stats": _read_stats(folder, digest),
        "published": _published(folder, digest),
    }

"""The dataset card of a generated dataset: README.md and croissant.json beside manifest.json
(docs/reference/shards.md, "Dataset card").

Both are written from the manifest and the shards' small count columns only, so a card is a
pure function of the dataset's content: the same seed gives the same bytes whatever the worker
count, executor, resume or merge (run-only settings are left out, and the manifest is named by
its content digest, :func:`content_digest`). ``legoeca stats --card`` adds the figure-3 plots
and shares (kept in ``card/``). :func:`check_card` is what ``legoeca validate`` runs.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import time
from pathlib import Path

import h5py

from .assembly import STATUSES
from .errors import UserError
from .seeds import SPLITS
from .shards.manifest import Manifest

README = "README.md"
CROISSANT = "croissant.json"
CARD_DIR = "card"  # figures and stats.json added by `legoeca stats --card`
STATS = "stats.json"
FIGURES = ("fig3a.png", "fig3b.png", "fig3c.png")
CONFORMS_TO = "http://mlcommons.org/croissant/1.0"
LICENSE_URL = "https://spdx.org/licenses/MIT.html"
#: what the Croissant 1.0 spec requires of every dataset (its "Required" metadata)
REQUIRED_KEYS = (
    "@context",
    "@type",
    "conformsTo",
    "name",
    "description",
    "license",
    "url",
    "creator",
    "datePublished",
)
#: the run-only settings of a generation config (they change no byte of the data)
RUN_ONLY = ("workers", "backend")
_MARK = "<!-- legoeca card:"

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
    d["config"] = {k: v for k, v in d["config"].items() if k not in RUN_ONLY}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def noise_text(noise: dict) -> str:
    """A ``--noise`` text for a NoiseConfig dict (``NoiseConfig.parse`` reads it back)."""
    if noise.get("levels"):
        sigma = "/".join(_num(v) for v in noise["levels"])
    elif noise["sigma_min"] == noise["sigma_max"]:
        sigma = _num(noise["sigma_min"])
    else:
        sigma = f"{_num(noise['sigma_min'])}-{_num(noise['sigma_max'])}"
    parts = [f"sigma={sigma}"]
    if noise["mean"]:
        parts.append(f"mean={_num(noise['mean'])}")
    lo, hi = noise["copies_min"], noise["copies_max"]
    parts.append(f"copies={lo}" if lo == hi else f"copies={lo}-{hi}")
    if noise.get("per", "step") != "step":
        parts.append(f"per={noise['per']}")
    return f"{noise['model']}:{','.join(parts)}"


def generate_command(config: dict) -> str | None:
    """The ``legoeca generate`` command that makes exactly this content config (any
    ``--workers``), or None when the config has settings the command line cannot give."""
    from .generate import GenerateConfig, parse_steps
    from .manual import ManualConfig
    from .noise import NoiseConfig

    content = {k: v for k, v in config.items() if k not in RUN_ONLY}
    m = content["manual"]
    steps = f"{m['min_steps']}-{m['max_steps']}"
    flags = {
        "--manuals": content["manuals"],
        "--seed": content["seed"],
        "--shard-size": content["shard_size"],
        "--noise": noise_text(content["noise"]),
        "--assembler": content["assembler"],
        "--image-size": m["image_size"],
        "--part-crop": content["part_crop"],
    }
    args = ["legoeca", "generate", *(x for k, v in flags.items() for x in (k, str(v)))]
    default = ManualConfig(image_size=m["image_size"])
    manual = default
    if (m["min_steps"], m["max_steps"]) != (default.min_steps, default.max_steps):
        args += ["--steps", steps]
        manual = ManualConfig(image_size=m["image_size"], **parse_steps(steps))
    try:
        rebuilt = GenerateConfig(
            manuals=content["manuals"],
            seed=content["seed"],
            shard_size=content["shard_size"],
            noise=NoiseConfig.parse(noise_text(content["noise"])),
            manual=manual,
            assembler=content["assembler"],
            assembler_options=content.get("assembler_options", {}),
            part_crop=content["part_crop"],
        )
    except (UserError, ValueError, KeyError):
        return None
    if rebuilt.content_dict() != content:
        return None
    for key, value in content.get("assembler_options", {}).items():
        args += ["-o", f"{key}={value}"]
    return shlex.join(args) + " --out DIR"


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
        "config": {k: v for k, v in manifest.config.items() if k not in RUN_ONLY},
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


# --------------------------------------------------------------------------- README.md


def readme(facts: dict) -> str:
    """The card a person reads (Markdown)."""
    t, cfg = facts["totals"], facts["config"]
    noise = noise_text(cfg["noise"])
    parts_total = sum(facts["statuses"].values()) or 1
    lines = [
        f"{_MARK} manifest content sha256 {facts['digest']}, manuals {t['manuals']}, "
        f"steps {t['steps']}, examples {t['examples']} -->",
        "# LEGO-ECA (generated by legoeca)",
        "",
        "Labelled LEGO assembly errors for single-step assembly error correction (the task of "
        "SCANet, IROS 2024). Each example is one answer of an assembler (MEPNet's role) to one "
        "step of a procedural LEGO manual, seen through a noise-injected manual image: the "
        "poses it gave, each part's status (correct, position error, rotation error, both), "
        "the matched true pose, a render of the erroneous assembly, an image of every part and "
        "the occupancy before and after. All data is synthetic: rendered from procedural "
        "manuals, no people, no personal data.",
        "",
        "## How it was made",
        "",
        "```sh",
        facts["command"] or "# made through the Python API; the full config is below",
        "```",
        "",
        f"- legoeca {facts['legoeca_version']}, shard schema {facts['schema_version']}; "
        "`--workers` changes no byte.",
        f"- Master seed {facts['seed']}. Manual i has seed `SeedSequence([{facts['seed']}, i])` "
        "(`legoeca.seeds.manual_seed`); its split comes from that seed "
        f"(fractions {cfg['splits']}), by manual, never by step.",
        f"- Noise: `{noise}`: each step image gets that many noisy copies, each copy drawn from "
        "`legoeca.seeds.noise_rng(seed, step, copy)`; identical answers of a step are dropped.",
        f"- Manuals: {cfg['manual']['min_steps']}-{cfg['manual']['max_steps']} steps, "
        f"{cfg['manual']['image_size']} px images, part crops {cfg['part_crop']} px; assembler "
        f"`{cfg['assembler']}`.",
        f"- Manifest: `manifest.json`, content sha256 `{facts['digest']}` (its JSON without "
        "`config.workers`/`config.backend`, sorted keys, no spaces).",
        "",
        "## Splits and counts",
        "",
        "| split | manuals | steps | examples |",
        "|---|---:|---:|---:|",
    ]
    for split in SPLITS:
        c = facts["splits"][split]
        lines.append(f"| {split} | {c['manuals']:,} | {c['steps']:,} | {c['examples']:,} |")
    lines += [
        f"| all | {t['manuals']:,} | {t['steps']:,} | {t['examples']:,} |",
        "",
        f"{len(facts['shards'])} shards; {t['all_correct']:,} examples have every part correct. "
        "Part statuses: "
        + ", ".join(
            f"{s} {100 * facts['statuses'].get(s, 0) / parts_total:.1f} %" for s in STATUSES
        )
        + ".",
        "",
    ]
    if facts["stats"]:
        lines += _stats_section(facts["stats"])
    lines += [
        "## Schema",
        "",
        "Each `shard-XXXXX.h5` holds five row-aligned tables (HDF5 groups of equal-length "
        "columns); parents point at children with `*_start` + `n_*`, children at parents with "
        "`*_row` (rows local to the shard). Images are uint8 RGB, gzip-compressed.",
        "",
        "| table / column | type, per-row shape | meaning |",
        "|---|---|---|",
        *(
            f"| `{tab}/{col}` | {facts['types'].get(f'{tab}/{col}', '')} | {meaning} |"
            for tab, col, _, meaning in SCHEMA
        ),
        "",
        "## How to load it",
        "",
        "```python",
        "from legoeca.shards import open_dataset",
        'ds = open_dataset("DIR")',
        'for ex in ds.examples(split="train"):',
        "    ex.part_ids, ex.predicted, ex.correct, ex.statuses, ex.render(), ex.part_images()",
        "",
        "from legoeca.shards.torch_dataset import LegoEcaDataset, collate_examples",
        'train = LegoEcaDataset("DIR", "train")  # dicts of tensors; HDF5 opened per worker',
        "",
        "# Hugging Face datasets (not a legoeca dependency): one table per call, chosen with",
        "# `features`; without it the builder zips the five tables and keeps only as many rows",
        "# as the shortest one (the manuals).",
        "import glob",
        "from datasets import Features, List, Value, load_dataset",
        'parts = Features({"example_parts": {"part_id": Value("string"),',
        '    "predicted": List(Value("float32"), length=4), "status": Value("int8")}})',
        'hf = load_dataset("hdf5", data_files=sorted(glob.glob("DIR/shard-*.h5")),',
        '                  features=parts, split="train")',
        "```",
        "",
        "`legoeca validate DIR` checks every shard (sha256, schema, counts) and this card against "
        "the manifest. `croissant.json` is the same card as Croissant 1.0 JSON-LD metadata.",
        "",
        "## Licence and citation",
        "",
        "The data is generated by legoeca and released under the same licence as legoeca, "
        "MIT. The task and metrics follow SCANet: Y. Wan, K. Zhou, J. Chen, H. Dong, "
        '"SCANet: Correcting LEGO Assembly Errors with Self-Correct Assembly Network", IROS '
        "2024.",
        "",
    ]
    return "\n".join(lines)


def _stats_section(stats: dict) -> list[str]:
    share = stats["status_share"]
    lines = [
        "## Figures (`legoeca stats --card`)",
        "",
        f"{stats['examples']:,} examples, {stats['parts_per_step']['mean']:.2f} parts per step; "
        "status share: " + ", ".join(f"{s} {100 * share[s]:.1f} %" for s in STATUSES) + ".",
        "",
    ]
    titles = {
        "fig3a.png": "parts per status, per example",
        "fig3b.png": "status share",
        "fig3c.png": "steps per manual",
    }
    for fig in FIGURES:
        lines += [f"![figure 3: {titles[fig]}]({CARD_DIR}/{fig})", ""]
    return lines


# --------------------------------------------------------------------------- croissant.json


def _context() -> dict:
    """The JSON-LD context of Croissant 1.0 (its recommended context, Appendix 1)."""
    cr = {
        k: f"cr:{k}"
        for k in (
            "citeAs",
            "column",
            "examples",
            "extract",
            "field",
            "fileProperty",
            "fileObject",
            "fileSet",
            "format",
            "includes",
            "isLiveDataset",
            "jsonPath",
            "key",
            "md5",
            "parentField",
            "path",
            "recordSet",
            "references",
            "regex",
            "repeated",
            "replace",
            "samplingRate",
            "equivalentProperty",
            "separator",
            "source",
            "subField",
            "transform",
        )
    }
    return {
        "@language": "en",
        "@vocab": "https://schema.org/",
        "sc": "https://schema.org/",
        "cr": "http://mlcommons.org/croissant/",
        "rai": "http://mlcommons.org/croissant/RAI/",
        "dct": "http://purl.org/dc/terms/",
        "legoeca": "https://legoeca.invalid/terms/",
        "conformsTo": "dct:conformsTo",
        "data": {"@id": "cr:data", "@type": "@json"},
        "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
        **cr,
        "examples": {"@id": "cr:examples", "@type": "@json"},
    }


def croissant(facts: dict) -> dict:
    """The card as Croissant 1.0 JSON-LD: metadata, every shard (sha256), one record set per
    table with each column's type and meaning, and the splits with their counts."""
    t = facts["totals"]
    distribution = [
        {
            "@type": "cr:FileObject",
            "@id": name,
            "name": name,
            "contentUrl": name,
            "encodingFormat": "application/x-hdf5",
            "sha256": sha,
        }
        for name, sha in facts["shards"]
    ]
    distribution.append(
        {
            "@type": "cr:FileSet",
            "@id": "shards",
            "name": "shards",
            "description": "every shard of the dataset",
            "encodingFormat": "application/x-hdf5",
            "includes": "shard-*.h5",
        }
    )
    record_sets = []
    for table in dict.fromkeys(tab for tab, _, _, _ in SCHEMA):
        record_sets.append(
            {
                "@type": "cr:RecordSet",
                "@id": table,
                "name": table,
                "description": f"the {table} table of every shard (HDF5 group /{table})",
                "field": [
                    {
                        "@type": "cr:Field",
                        "@id": f"{table}/{col}",
                        "name": f"{table}/{col}",
                        "description": meaning,
                        "dataType": dtype,
                        "source": {"fileSet": {"@id": "shards"}, "extract": {"column": col}},
                    }
                    for tab, col, dtype, meaning in SCHEMA
                    if tab == table
                ],
            }
        )
    record_sets.append(
        {
            "@type": "cr:RecordSet",
            "@id": "splits",
            "name": "splits",
            "description": "the splits (by manual) and their counts",
            "key": {"@id": "splits/name"},
            "field": [
                {
                    "@type": "cr:Field",
                    "@id": f"splits/{k}",
                    "name": f"splits/{k}",
                    "dataType": "sc:Text" if k == "name" else "sc:Integer",
                }
                for k in ("name", "manuals", "steps", "examples")
            ],
            "data": [
                {
                    "splits/name": s,
                    **{
                        f"splits/{k}": facts["splits"][s][k]
                        for k in ("manuals", "steps", "examples")
                    },
                }
                for s in SPLITS
            ],
        }
    )
    return {
        "@context": _context(),
        "@type": "sc:Dataset",
        "conformsTo": CONFORMS_TO,
        "name": "LEGO-ECA",
        "description": (
            f"LEGO assembly errors for single-step assembly error correction: {t['manuals']} "
            f"procedural manuals, {t['steps']} steps, {t['examples']} labelled assembler "
            "answers (synthetic, generated by legoeca)."
        ),
        "license": LICENSE_URL,
        "url": README,
        "creator": {"@type": "sc:Organization", "name": "legoeca"},
        "datePublished": facts["published"],
        "version": facts["legoeca_version"],
        "citeAs": (
            "Y. Wan, K. Zhou, J. Chen, H. Dong. SCANet: Correcting LEGO Assembly Errors with "
            "Self-Correct Assembly Network. IROS 2024. (Task and metrics; data generated by "
            "legoeca.)"
        ),
        "keywords": ["LEGO", "assembly", "error correction", "synthetic", "robotics"],
        "isLiveDataset": False,
        "rai:dataCollection": facts["command"] or "legoeca.generate.run_generate (Python API)",
        "rai:personalSensitiveInformation": "None: synthetic renders of procedural LEGO models.",
        "legoeca:manifestContentSha256": facts["digest"],
        "legoeca:config": facts["config"],
        "distribution": distribution,
        "recordSet": record_sets,
    }


# --------------------------------------------------------------------------- write and check


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_card(folder: Path | str, manifest: Manifest) -> dict:
    """Write README.md and croissant.json for the (complete) dataset in ``folder``."""
    folder = Path(folder)
    facts = card_facts(folder, manifest)
    _write(folder / CROISSANT, json.dumps(croissant(facts), indent=1, sort_keys=True) + "\n")
    _write(folder / README, readme(facts))
    return facts


def add_stats(folder: Path | str, manifest: Manifest, summary: dict, figures: Path) -> None:
    """Keep the figure-3 plots and summary of ``legoeca stats`` in ``folder/card`` and write
    the card again with them."""
    folder = Path(folder)
    card = folder / CARD_DIR
    card.mkdir(exist_ok=True)
    for fig in FIGURES:
        shutil.copyfile(Path(figures) / fig, card / (fig + ".tmp"))
        os.replace(card / (fig + ".tmp"), card / fig)
    stats = {**summary, "manifest_content_sha256": content_digest(manifest)}
    _write(card / STATS, json.dumps(stats, indent=1, sort_keys=True) + "\n")
    write_card(folder, manifest)


def check_card(folder: Path | str, manifest: Manifest) -> str:
    """UserError naming the file and field unless the card agrees with the manifest (its
    content digest, totals, per-split counts, shard checksums, Croissant's required keys);
    returns a one-line note, e.g. that the folder has no card."""
    folder = Path(folder)
    paths = [folder / README, folder / CROISSANT]
    if not any(p.exists() for p in paths):
        return "no dataset card (README.md, croissant.json): `legoeca stats DIR --card` writes one"
    for p in paths:
        if not p.is_file():
            raise UserError(f"{p}: missing (the card has README.md and croissant.json)")
    path = folder / CROISSANT
    try:
        doc = json.loads(path.read_text())
    except ValueError as exc:
        raise UserError(f"{path}: not JSON ({exc})") from None
    missing = [k for k in REQUIRED_KEYS if k not in doc]
    if missing:
        raise UserError(f"{path}: missing Croissant key {missing[0]!r}")
    if doc["conformsTo"] != CONFORMS_TO or doc["@type"] != "sc:Dataset":
        raise UserError(f"{path}: not a Croissant 1.0 dataset (conformsTo, @type)")
    facts = card_facts(folder, manifest)
    if doc.get("legoeca:manifestContentSha256") != facts["digest"]:
        raise UserError(
            f"{path}: written for another manifest (content sha256 "
            f"{str(doc.get('legoeca:manifestContentSha256'))[:12]}…, manifest "
            f"{facts['digest'][:12]}…); rerun `legoeca stats DIR --card` to rewrite the card"
        )
    want = croissant(facts)
    for key in ("distribution", "recordSet", "description", "legoeca:config"):
        if doc.get(key) != want[key]:
            raise UserError(f"{path}: {key} does not match the manifest and shards")
    text = (folder / README).read_text()
    head = readme(facts).splitlines()[0]
    if not text.startswith(head):
        raise UserError(
            f"{folder / README}: its first line does not match the manifest (want {head!r})"
        )
    stats_file = folder / CARD_DIR / STATS
    if stats_file.exists() and facts["stats"] is None:
        raise UserError(f"{stats_file}: computed on another manifest; rerun `legoeca stats --card`")
    if facts["stats"] and facts["stats"]["examples"] != facts["totals"]["examples"]:
        raise UserError(
            f"{stats_file}: {facts['stats']['examples']} examples, manifest says "
            f"{facts['totals']['examples']}"
        )
    return f"card OK ({README}, {CROISSANT}, manifest content sha256 {facts['digest'][:12]}…)"

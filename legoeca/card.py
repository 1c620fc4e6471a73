"""The dataset card of a generated dataset: README.md and croissant.json beside manifest.json
(docs/reference/shards.md, "Dataset card"), written, extended with `legoeca stats --card`'s
figures, and checked.

Both are written from the manifest and the shards' small count columns only
(`legoeca.card_facts`, rendered by `legoeca.card_render`), so a card is a pure function of the
dataset's content: the same seed gives the same bytes whatever the worker count, executor,
resume or merge (run-only settings are left out, and the manifest is named by its content
digest). ``legoeca stats --card`` adds the figure-3 plots and shares (kept in ``card/``).
:func:`check_card` is what ``legoeca validate`` runs.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from . import atomic
from .card_facts import CARD_DIR, CROISSANT, FIGURES, README, STATS, card_facts, content_digest
from .card_render import CONFORMS_TO, croissant, readme
from .errors import UserError
from .shards.manifest import Manifest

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


def write_card(folder: Path | str, manifest: Manifest) -> dict:
    """Write README.md and croissant.json for the (complete) dataset in ``folder``."""
    folder = Path(folder)
    facts = card_facts(folder, manifest)
    atomic.write_text(
        folder / CROISSANT, json.dumps(croissant(facts), indent=1, sort_keys=True) + "\n"
    )
    atomic.write_text(folder / README, readme(facts))
    return facts


def add_stats(folder: Path | str, manifest: Manifest, summary: dict, figures: Path) -> None:
    """Keep the figure-3 plots and summary of ``legoeca stats`` in ``folder/card`` and write
    the card again with them."""
    folder = Path(folder)
    card = folder / CARD_DIR
    card.mkdir(exist_ok=True)
    for fig in FIGURES:
        with atomic.writing(card / fig) as tmp:
            shutil.copyfile(Path(figures) / fig, tmp)
    stats = {**summary, "manifest_content_sha256": content_digest(manifest)}
    atomic.write_text(card / STATS, json.dumps(stats, indent=1, sort_keys=True) + "\n")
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

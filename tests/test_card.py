"""The dataset card (README.md, croissant.json): its counts equal the manifest's and a direct
count, croissant.json is Croissant 1.0 JSON-LD with the required keys (and passes mlcroissant
when installed), validate catches a card that disagrees, and `stats --card` adds the figures."""

from __future__ import annotations

import json
import shutil

import h5py
import pytest
from click.testing import CliRunner
from test_generate import tiny

from legoeca.card import REQUIRED_KEYS, check_card
from legoeca.card_facts import CROISSANT, README, SCHEMA, content_digest
from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.genconfig import GenerateConfig, generate_command
from legoeca.generate import run_generate
from legoeca.shards import open_dataset, read_manifest


@pytest.fixture(scope="module")
def dataset(tiny_dataset_4x2):
    """`tiny(manuals=4, shard_size=2)` generated once per session (conftest.py), read-only."""
    return tiny_dataset_4x2


def croissant_of(folder) -> dict:
    return json.loads((folder / CROISSANT).read_text())


def test_card_counts_equal_the_manifest_and_a_direct_count(dataset):
    m = read_manifest(dataset)
    doc = croissant_of(dataset)
    splits = {
        r["splits/name"]: r
        for r in next(r for r in doc["recordSet"] if r["name"] == "splits")["data"]
    }
    reader = open_dataset(dataset)
    for split in ("train", "val", "test"):
        entries = list(reader.manual_entries(split))
        assert splits[split]["splits/manuals"] == len(entries)
        assert splits[split]["splits/steps"] == sum(len(e.manual.steps) for e in entries)
        assert splits[split]["splits/examples"] == sum(1 for _ in reader.examples(split))
    total = {k: sum(r[f"splits/{k}"] for r in splits.values()) for k in ("manuals", "steps")}
    assert total == {
        "manuals": sum(s.manuals for s in m.shards),
        "steps": sum(s.steps for s in m.shards),
    }
    assert sum(r["splits/examples"] for r in splits.values()) == m.examples
    first = (dataset / README).read_text().splitlines()[0]
    assert content_digest(m) in first
    assert f"manuals 4, steps {total['steps']}, examples {m.examples}" in first
    assert f"| all | 4 | {total['steps']:,} | {m.examples:,} |" in (dataset / README).read_text()
    files = {d["name"]: d.get("sha256") for d in doc["distribution"]}
    assert {s.file: s.sha256 for s in m.shards}.items() <= files.items()


def test_croissant_has_the_spec_required_keys(dataset):
    doc = croissant_of(dataset)
    for key in REQUIRED_KEYS:
        assert doc.get(key), key
    ctx = doc["@context"]
    assert ctx["@vocab"] == "https://schema.org/" and ctx["cr"] == "http://mlcommons.org/croissant/"
    assert (
        doc["@type"] == "sc:Dataset" and doc["conformsTo"] == "http://mlcommons.org/croissant/1.0"
    )
    for d in doc["distribution"]:
        assert d["@type"] in ("cr:FileObject", "cr:FileSet") and d["encodingFormat"]
        if d["@type"] == "cr:FileObject":
            assert d["contentUrl"] and len(d["sha256"]) == 64
    ids = {d["@id"] for d in doc["distribution"]}
    for rs in doc["recordSet"]:
        assert rs["@type"] == "cr:RecordSet" and rs["field"]
        for f in rs["field"]:
            assert f["dataType"] and f["@id"].startswith(rs["name"] + "/")
            if "source" in f:
                assert f["source"]["fileSet"]["@id"] in ids


def test_schema_lists_every_column_of_a_shard(dataset):
    with h5py.File(next(dataset.glob("shard-*.h5"))) as f:
        stored = {(g, c) for g in f for c in f[g]}
    assert stored == {(t, c) for t, c, _, _ in SCHEMA}


def test_croissant_passes_mlcroissant(dataset):
    why = "mlcroissant is not installed: make install (pip install -e '.[croissant]')"
    mlc = pytest.importorskip("mlcroissant", reason=why)
    ds = mlc.Dataset(jsonld=str(dataset / CROISSANT))
    assert not ds.metadata.ctx.issues.errors
    rows = {r["splits/name"]: r["splits/examples"] for r in ds.records("splits")}
    rows = {(k.decode() if isinstance(k, bytes) else k): v for k, v in rows.items()}
    assert sum(rows.values()) == read_manifest(dataset).examples


def test_the_command_on_the_card_makes_the_same_config(dataset, monkeypatch):
    m = read_manifest(dataset)
    command = generate_command(m.config)
    assert command.startswith("legoeca generate ") and command.endswith("--out DIR")
    seen = {}

    def fake_run(config, out, **kw):  # stop before any work: only the parsed config matters
        seen["config"] = config
        raise UserError("stop")

    monkeypatch.setattr("legoeca.generate.run_generate", fake_run)
    args = command.split()[2:-2] + ["--out", "x", "--workers", "3"]
    r = CliRunner().invoke(main, ["generate", *args])
    assert r.exit_code == 2 and "stop" in r.output
    assert seen["config"].content_dict() == GenerateConfig.from_dict(m.config).content_dict()


def test_validate_checks_the_card(dataset, tmp_path):
    runner = CliRunner()
    r = runner.invoke(main, ["validate", str(dataset)])
    assert r.exit_code == 0 and "card OK" in r.output
    d = tmp_path / "d"
    shutil.copytree(dataset, d)
    doc = croissant_of(d)
    splits = next(rs for rs in doc["recordSet"] if rs["name"] == "splits")
    splits["data"][0]["splits/examples"] += 1
    (d / CROISSANT).write_text(json.dumps(doc))
    r = runner.invoke(main, ["validate", str(d)])
    assert r.exit_code == 2 and "croissant.json: recordSet does not match" in r.output
    doc["recordSet"] = croissant_of(dataset)["recordSet"]
    del doc["license"]
    (d / CROISSANT).write_text(json.dumps(doc))
    with pytest.raises(UserError, match="missing Croissant key 'license'"):
        check_card(d, read_manifest(d))
    shutil.copyfile(dataset / CROISSANT, d / CROISSANT)
    text = (d / README).read_text().replace("manuals 4,", "manuals 5,", 1)
    (d / README).write_text(text)
    with pytest.raises(UserError, match="README.md: its first line"):
        check_card(d, read_manifest(d))
    (d / README).unlink()
    (d / CROISSANT).unlink()
    assert "no dataset card" in check_card(d, read_manifest(d))


def test_stats_card_adds_the_figures(dataset, tmp_path):
    d = tmp_path / "d"
    shutil.copytree(dataset, d)
    before = (d / README).read_text()
    r = CliRunner().invoke(main, ["stats", str(d), "--out", str(tmp_path / "s"), "--card"])
    assert r.exit_code == 0, r.output
    text = (d / README).read_text()
    assert "## Figures" in text and "](card/fig3a.png)" in text and text != before
    for fig in ("fig3a.png", "fig3b.png", "fig3c.png"):
        assert (d / "card" / fig).read_bytes()[:4] == b"\x89PNG"
    assert "card OK" in CliRunner().invoke(main, ["validate", str(d)]).output
    # generating again (a resume with nothing to do) keeps the figures and the bytes
    cro = (d / CROISSANT).read_bytes()
    run_generate(tiny(manuals=4, shard_size=2), d, progress=False, log=lambda m: None)
    assert (d / README).read_text() == text and (d / CROISSANT).read_bytes() == cro

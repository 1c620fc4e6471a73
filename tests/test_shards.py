"""Shard writer, manifest, streaming reader, validation and the torch Dataset, on hand-made
records (no rendering)."""

import hashlib
import json

import numpy as np
import pytest

from legoeca.assembly import STATUSES, Assembly, Pose
from legoeca.errors import UserError
from legoeca.manual import ManualConfig, generate_manual
from legoeca.shards import (
    Manifest,
    ShardEntry,
    ShardWriter,
    open_dataset,
    shard_examples,
    unpack_occupancy,
    validate,
)
from legoeca.shards.schema import (
    ExampleRecord,
    ManualRecord,
    PartRecord,
    StepRecord,
    pack_occupancy,
)

SIZE, CROP = 32, 16


def make_record(index: int, seed: int) -> ManualRecord:
    """A manual with synthetic images: example e of step k predicts each part moved e studs."""
    manual = generate_manual(seed, ManualConfig(min_steps=3, max_steps=3, image_size=SIZE))
    rng = np.random.default_rng(seed)
    shape = Assembly()
    steps = []
    for k, step in enumerate(manual.steps):
        before = pack_occupancy(shape.grid)
        examples = []
        for e in range(2):
            parts = []
            for i, p in enumerate(step.parts):
                pred = Pose(p.pose.x + e, p.pose.y, p.pose.z, p.pose.yaw)
                parts.append(
                    PartRecord(
                        p.part_id,
                        "brick",
                        p.color,
                        pred,
                        p.pose,
                        "correct" if e == 0 else "position",
                        i,
                        rng.integers(0, 255, (CROP, CROP, 3), np.uint8),
                    )
                )
            examples.append(
                ExampleRecord(
                    e,
                    {"model": "gaussian", "sigma": 10.0 + e, "mean": 0.0},
                    parts,
                    rng.integers(0, 255, (SIZE, SIZE, 3), np.uint8),
                    before,
                )
            )
        steps.append(
            StepRecord(
                k,
                np.full((SIZE, SIZE, 3), k, np.uint8),
                list(step.parts),
                ["brick"] * len(step.parts),
                before,
                examples,
            )
        )
        for p in step.parts:
            shape.add(p, check=False)
    return ManualRecord(index, seed, ["train", "val", "test"][index % 3], manual.to_json(), steps)


def write_dataset(folder, shards=((0, 1), (2,))):
    entries = []
    for s, indices in enumerate(shards):
        with ShardWriter(folder / f"shard-{s:05d}.h5", {"shard": s}) as w:
            for i in indices:
                w.add_manual(make_record(i, 100 + i))
            info = w.close()
        entries.append(
            ShardEntry(
                s, info.file, indices[0], info.manuals, info.steps, info.examples, info.sha256
            )
        )
    m = Manifest({"test": True}, 7, len(shards), entries)
    m.write(folder)
    return m


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ds")
    write_dataset(folder)
    return folder


def test_occupancy_packing_round_trips():
    a = Assembly()
    a.add(generate_manual(3, ManualConfig(min_steps=2, max_steps=2)).steps[0].parts[0])
    packed = pack_occupancy(a.grid)
    assert packed.shape == (130**3 // 8,) and packed.dtype == np.uint8
    assert np.array_equal(unpack_occupancy(packed), a.grid)


def test_writer_is_deterministic_and_atomic(tmp_path):
    digests = []
    for name in ("a.h5", "b.h5"):
        with ShardWriter(tmp_path / name, {"shard": 0}) as w:
            w.add_manual(make_record(0, 5))
            digests.append(w.close().sha256)
    assert digests[0] == digests[1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h5", "b.h5"]
    with pytest.raises(RuntimeError), ShardWriter(tmp_path / "c.h5") as w:
        w.add_manual(make_record(0, 5))
        raise RuntimeError("worker died")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h5", "b.h5"]  # no c.h5, no .tmp


def test_reader_round_trips_every_field(dataset):
    reader = open_dataset(dataset)
    assert reader.manifest.seed == 7 and reader.manifest.complete
    examples = list(reader.examples())
    records = [make_record(i, 100 + i) for i in range(3)]
    want = [(r, s, e, ex) for r in records for s in r.steps for e, ex in enumerate(s.examples)]
    assert len(examples) == len(want) == len(reader)
    for got, (r, s, e, ex) in zip(examples, want, strict=True):
        assert (got.manual_index, got.manual_seed, got.split) == (r.index, r.seed, r.split)
        assert (got.step, got.example, got.copy) == (s.step, e, ex.copy)
        assert got.noise == ex.noise
        assert got.part_ids == tuple(p.part_id for p in ex.parts)
        assert got.predicted == tuple(p.predicted for p in ex.parts)
        assert got.correct == tuple(p.correct for p in ex.parts)
        assert got.statuses == tuple(p.status for p in ex.parts)
        assert got.all_correct == ex.all_correct
        assert np.array_equal(got.render(), ex.render)
        assert np.array_equal(got.manual_image(), s.image)
        assert np.array_equal(got.part_images(), np.stack([p.image for p in ex.parts]))
        assert np.array_equal(got.occupancy_after(), unpack_occupancy(ex.occupancy_after))
    # lazy arrays still load once the iteration has moved past the shard
    assert examples[0].render().shape == (SIZE, SIZE, 3)


def test_reader_filters_by_split_and_rebuilds_manuals(dataset):
    reader = open_dataset(dataset)
    entries = list(reader.manual_entries())
    assert [e.index for e in entries] == [0, 1, 2]
    assert [e.split for e in entries] == ["train", "val", "test"]
    for e in entries:
        m = generate_manual(e.seed, ManualConfig(min_steps=3, max_steps=3, image_size=SIZE))
        assert e.manual.to_json() == m.to_json()
    assert [m.seed for m in reader.manuals("val")] == [101]
    assert {ex.split for ex in reader.examples("test")} == {"test"}
    with pytest.raises(UserError, match="split"):
        list(reader.examples("holdout"))


def test_validate_accepts_a_good_dataset(dataset):
    assert validate(dataset).examples == open_dataset(dataset).manifest.examples


def copy_dataset(src, dst):
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def test_validate_catches_truncated_shard(dataset, tmp_path):
    d = copy_dataset(dataset, tmp_path / "d")
    p = d / "shard-00001.h5"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(UserError, match="shard-00001.h5: sha256"):
        validate(d)


def test_validate_catches_tampered_shard(dataset, tmp_path):
    d = copy_dataset(dataset, tmp_path / "d")
    p = d / "shard-00000.h5"
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(UserError, match="shard-00000.h5: sha256"):
        validate(d)


def test_validate_catches_missing_shard_and_wrong_counts(dataset, tmp_path):
    d = copy_dataset(dataset, tmp_path / "d")
    (d / "shard-00001.h5").unlink()
    with pytest.raises(UserError, match="shard-00001.h5: missing"):
        validate(d)
    d = copy_dataset(dataset, tmp_path / "e")
    m = json.loads((d / "manifest.json").read_text())
    m["shards"][0]["examples"] += 1
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError, match="shard-00000.h5: .* examples stored, manifest says"):
        validate(d)


def test_validate_catches_schema_version_and_incomplete_run(dataset, tmp_path):
    d = copy_dataset(dataset, tmp_path / "d")
    m = json.loads((d / "manifest.json").read_text())
    m["schema_version"] = 99
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError, match="schema version 99"):
        validate(d)
    d = copy_dataset(dataset, tmp_path / "e")
    m = json.loads((d / "manifest.json").read_text())
    m["shards_total"] = 3
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError, match="incomplete run, 2 of 3 shards"):
        validate(d)
    with pytest.raises(UserError, match="no manifest"):
        validate(tmp_path)


def _as_schema(folder, version, shards=None):
    """Stamp `folder`'s shards `shards` with schema `version` (default: every shard, and the
    manifest too), keeping the manifest's checksums true."""
    import h5py

    m = json.loads((folder / "manifest.json").read_text())
    if shards is None:
        m["schema_version"] = version
    for s in m["shards"]:
        if shards is None or s["file"] in shards:
            with h5py.File(folder / s["file"], "a") as f:
                f.attrs["schema_version"] = version
        s["sha256"] = hashlib.sha256((folder / s["file"]).read_bytes()).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(m))


def test_schema_1_folders_are_read_but_each_shard_must_match_its_manifest(dataset, tmp_path):
    """Schema 1 differs only in how part images were drawn (docs/reference/shards.md, "Part crops"):
    its folders validate and read as before; a shard of another version than its manifest's
    is refused by name."""
    d = copy_dataset(dataset, tmp_path / "v1")
    _as_schema(d, 1)
    assert validate(d).schema_version == 1
    want = [ex.row for ex in open_dataset(dataset).examples()]
    assert [ex.row for ex in open_dataset(d).examples()] == want
    mixed = copy_dataset(dataset, tmp_path / "mixed")
    _as_schema(mixed, 1, shards={"shard-00001.h5"})
    with pytest.raises(UserError, match="shard-00001.h5: schema version 1, expected 2"):
        validate(mixed)


def test_shard_examples_streams_one_file(dataset):
    rows = [ex.row for ex in shard_examples(dataset / "shard-00001.h5")]
    assert rows == list(range(len(rows))) and rows


def test_manifest_is_stable_json(dataset):
    text = (dataset / "manifest.json").read_text()
    m = json.loads(text)
    assert [s["file"] for s in m["shards"]] == ["shard-00000.h5", "shard-00001.h5"]
    assert m["complete"] is True and m["schema_version"] == 2
    digest = hashlib.sha256((dataset / "shard-00000.h5").read_bytes()).hexdigest()
    assert m["shards"][0]["sha256"] == digest


def test_torch_dataset_and_collate(dataset):
    torch = pytest.importorskip("torch")
    from torch.utils.data import DataLoader

    from legoeca.shards.torch_dataset import LegoEcaDataset, collate_examples

    ds = LegoEcaDataset(dataset)
    assert len(ds) == open_dataset(dataset).manifest.examples
    item = ds[3]
    assert item["render"].shape == (3, SIZE, SIZE) and item["render"].dtype == torch.uint8
    assert item["occupancy_before"].shape == (130, 130, 130)
    assert item["part_images"].shape[1:] == (3, CROP, CROP)
    assert set(item["status"].tolist()) <= set(range(len(STATUSES)))
    assert len(LegoEcaDataset(dataset, "val")) + len(LegoEcaDataset(dataset, "train")) + len(
        LegoEcaDataset(dataset, "test")
    ) == len(ds)
    loader = DataLoader(
        LegoEcaDataset(dataset, voxels=False),
        batch_size=5,
        num_workers=2,
        collate_fn=collate_examples,
    )
    batches = list(loader)
    assert sum(len(b["step"]) for b in batches) == len(ds)
    b = batches[0]
    assert b["part_mask"].shape == b["status"].shape
    assert (b["status"][~b["part_mask"]] == -1).all()

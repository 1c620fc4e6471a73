"""End-to-end generation on tiny configs: determinism across worker counts, resume after an
interruption, failure reporting, labels consistent with ground truth, and the CLI."""

import calendar
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from legoeca.assembly import Pose, pose_status
from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.genconfig import GenerateConfig
from legoeca.generate import ManualFailed, run_generate
from legoeca.manual import ManualConfig, generate_manual
from legoeca.manual_records import generate_manual_records
from legoeca.noise import NoiseConfig, apply_noise
from legoeca.parts import default_catalog
from legoeca.seeds import manual_seed, noise_rng, split_of
from legoeca.shards import open_dataset, validate

HERE = Path(__file__).resolve().parent


class RandomAssembler:
    """Test-only assembler: a deterministic function of its input that locks each part onto a
    free stud with a random yaw (and puts a first part at the origin), so labels vary."""

    name = "random-test"

    def __init__(self, env) -> None:
        self.renderer = env.renderer

    def assemble(self, step):
        rng = np.random.default_rng(zlib.crc32(step.image.tobytes()) % 3)
        free = step.shape.free_studs()
        poses = []
        for _ in step.parts:
            if len(free) == 0:
                poses.append(Pose(0, 0, 0, int(rng.integers(2))))
            else:
                s = free[int(rng.integers(len(free)))]
                poses.append(Pose.from_half(int(s[0]), int(s[1]), int(s[2]), int(rng.integers(4))))
        return poses


class FailingAssembler(RandomAssembler):
    """Test-only assembler that breaks on the first step with more than one part."""

    def assemble(self, step):
        if len(step.parts) > 1:
            raise RuntimeError("lost track of the studs")
        return super().assemble(step)


ASSEMBLER = f"{RandomAssembler.__module__}:RandomAssembler"
#: tiny()'s content on the command line (with --manuals 3 --seed 11 it makes `reference`)
TINY_FLAGS = [
    "--assembler",
    ASSEMBLER,
    "--noise",
    "gaussian:copies=2-3",
    "--image-size",
    "64",
    "--steps",
    "3-4",
    "--part-crop",
    "32",
]


def tiny(**kw) -> GenerateConfig:
    base = dict(
        manuals=3,
        seed=11,
        shard_size=1,
        workers=1,
        assembler=ASSEMBLER,
        noise=NoiseConfig(copies_min=2, copies_max=3),
        manual=ManualConfig(min_steps=3, max_steps=4, mean_steps=3.5, image_size=64),
        part_crop=32,
    )
    base.update(kw)
    return GenerateConfig(**base)


def digests(folder: Path) -> dict[str, str]:
    m = json.loads((folder / "manifest.json").read_text())
    return {s["file"]: s["sha256"] for s in m["shards"]}


@pytest.fixture(scope="module")
def reference(tiny_run):
    """`tiny()` generated once per session (conftest.py): (folder, summary), read-only."""
    return tiny_run


def test_reference_run_is_valid_and_summarised(reference):
    out, summary = reference
    m = validate(out)
    assert m.complete and len(m.shards) == 3 and summary.manuals == 3
    assert summary.examples == m.examples > 0
    assert sum(summary.statuses.values()) > 0
    text = summary.format()
    assert "3 manuals" in text and f"{summary.examples} examples" in text and "1429" in text
    assert not list(out.glob("*.tmp"))


def same_card_date(reference: Path, monkeypatch) -> None:
    """Make a new card carry the reference card's date (its one field that is not content)."""
    day = json.loads((reference / "croissant.json").read_text())["datePublished"]
    epoch = calendar.timegm(time.strptime(day, "%Y-%m-%d"))
    monkeypatch.setenv("SOURCE_DATE_EPOCH", str(epoch))


def test_two_workers_give_identical_bytes(reference, tmp_path, monkeypatch):
    out, _ = reference
    same_card_date(out, monkeypatch)
    run_generate(tiny(workers=2), tmp_path, progress=False, log=lambda m: None)
    assert digests(tmp_path) == digests(out)
    for name in [*digests(out), "README.md", "croissant.json"]:
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes()


def test_records_are_a_pure_function_of_config_and_index(reference):
    out, _ = reference
    rec = generate_manual_records(tiny(), 1)
    stored = [ex for ex in open_dataset(out).examples() if ex.manual_index == 1]
    got = [(s.step, p.predicted) for s in rec.steps for ex in s.examples for p in ex.parts]
    want = [(ex.step, pose) for ex in stored for pose in ex.predicted]
    assert got == want
    assert rec.seed == manual_seed(11, 1) == stored[0].manual_seed


def test_labels_agree_with_ground_truth(reference):
    out, _ = reference
    cat = default_catalog()
    reader = open_dataset(out)
    manuals = {e.index: e.manual for e in reader.manual_entries()}
    cfg = tiny()
    for idx, man in manuals.items():
        assert man.to_json() == generate_manual(manual_seed(11, idx), cfg.manual).to_json()
    seen_steps = set()
    for ex in reader.examples():
        step = manuals[ex.manual_index].steps[ex.step]
        truth = [p.pose for p in step.parts]
        assert sorted(ex.part_ids) == sorted(p.part_id for p in step.parts)
        for pid, pred, corr, st, ti in zip(
            ex.part_ids, ex.predicted, ex.correct, ex.statuses, ex.truth_index, strict=True
        ):
            assert corr == truth[ti]
            assert st == pose_status(cat[pid], pred, corr)
        assert ex.all_correct == all(s == "correct" for s in ex.statuses)
        assert ex.split == split_of(ex.manual_seed)
        seen_steps.add((ex.manual_index, ex.step))
    # every step of every manual has at least one example
    assert seen_steps == {(i, k) for i, m in manuals.items() for k in range(len(m.steps))}


def test_noise_params_reproduce_the_noisy_image(reference):
    out, _ = reference
    ex = next(open_dataset(out).examples())
    clean = ex.manual_image()
    _, params = apply_noise(clean, noise_rng(ex.manual_seed, ex.step, ex.copy), tiny().noise)
    assert params == ex.noise


def test_resume_redoes_damaged_and_missing_shards(reference, tmp_path):
    out, _ = reference
    d = tmp_path / "d"
    shutil.copytree(out, d)
    p = d / "shard-00001.h5"
    p.write_bytes(p.read_bytes()[:1000])  # truncated
    (d / "shard-00002.h5").unlink()
    (d / "shard-00002.h5.tmp").write_bytes(b"half a shard")  # a writer killed mid-way
    logs = []
    summary = run_generate(tiny(), d, progress=False, log=logs.append)
    assert summary.kept == [0] and summary.made == [1, 2]
    assert "keeping 1 complete shards" in logs[0] and "[1, 2]" in logs[0]
    assert digests(d) == digests(out)
    assert not list(d.glob("*.tmp"))
    validate(d)
    for name in ("README.md", "croissant.json"):  # the card of the resumed run is the same
        assert (d / name).read_bytes() == (out / name).read_bytes()


def test_killed_run_resumes_to_the_same_bytes(reference, tmp_path):
    out, _ = reference
    d = tmp_path / "k"
    env = dict(os.environ, PYTHONPATH=f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    args = [
        sys.executable,
        "-m",
        "legoeca.cli",
        "generate",
        "--manuals",
        "3",
        "--seed",
        "11",
        "--shard-size",
        "1",
        "--workers",
        "1",
        "--out",
        str(d),
        "--no-progress",
        *TINY_FLAGS,
    ]
    proc = subprocess.Popen(
        args,
        env=env,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:
        mf = d / "manifest.json"
        if mf.exists() and json.loads(mf.read_text())["shards"]:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = json.loads((d / "manifest.json").read_text())
    assert not kept["complete"] and 1 <= len(kept["shards"]) < 3
    with pytest.raises(UserError, match="incomplete run"):
        validate(d)
    done = subprocess.run(
        args + ["--part-crop", "32"], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "resuming" in done.stdout
    assert digests(d) == digests(out)
    validate(d)


def test_other_config_in_the_folder_is_refused(reference, tmp_path):
    out, _ = reference
    d = tmp_path / "d"
    shutil.copytree(out, d)
    with pytest.raises(UserError, match="another config .*noise"):
        run_generate(tiny(noise=NoiseConfig(sigma_min=1, sigma_max=2)), d, progress=False)


def test_folder_of_another_schema_version_is_refused(reference, tmp_path):
    """A folder written before the part crops changed (schema 1) is not resumed into."""
    out, _ = reference
    d = tmp_path / "d"
    shutil.copytree(out, d)
    m = json.loads((d / "manifest.json").read_text())
    m["schema_version"] = 1
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError, match="schema version 1, this legoeca writes 2"):
        run_generate(tiny(), d, progress=False)


def test_unwritable_folder_is_a_user_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(UserError, match="cannot write to"):
        run_generate(tiny(), blocker / "out", progress=False)


@pytest.mark.parametrize("workers", [1, 2])
def test_worker_failure_names_the_manual(tmp_path, workers):
    cfg = tiny(
        manuals=2, workers=workers, assembler=f"{FailingAssembler.__module__}:FailingAssembler"
    )
    with pytest.raises(
        ManualFailed,
        match=r"manual \d \(seed \d+\) failed: RuntimeError: "
        "lost track of the studs",
    ):
        run_generate(cfg, tmp_path, progress=False, log=lambda m: None)
    assert not list(tmp_path.glob("*.tmp"))
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert not m["complete"]


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"manuals": 0}, "--manuals"),
        ({"shard_size": 0}, "--shard-size"),
        ({"workers": 0}, "--workers"),
        ({"splits": (0.5, 0.5, 0.5)}, "split fractions"),
    ],
)
def test_bad_options_are_user_errors(kw, match):
    with pytest.raises(UserError, match=match):
        tiny(**kw)


def test_bad_assembler_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="--assembler"):
        run_generate(tiny(assembler="no_such_module:X"), tmp_path, progress=False)


def test_splits_are_by_manual_and_near_80_10_10():
    splits = [split_of(manual_seed(0, i)) for i in range(3000)]
    shares = {s: splits.count(s) / len(splits) for s in ("train", "val", "test")}
    assert abs(shares["train"] - 0.8) < 0.03 and abs(shares["val"] - 0.1) < 0.02
    assert split_of(manual_seed(0, 5)) == split_of(manual_seed(0, 5))


def test_cli_validate_show_and_errors(reference, tmp_path):
    out, _ = reference
    runner = CliRunner()
    r = runner.invoke(main, ["validate", str(out)])
    assert r.exit_code == 0 and "OK, 3 shards" in r.output
    png = tmp_path / "ex.png"
    r = runner.invoke(main, ["show", str(out), "--example", "2", "--out", str(png)])
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = runner.invoke(main, ["show", str(out), "--example", "9999", "--out", str(png)])
    assert r.exit_code == 2 and "--example 9999" in r.output
    d = tmp_path / "t"
    shutil.copytree(out, d)
    (d / "shard-00000.h5").write_bytes(b"oops")
    r = runner.invoke(main, ["validate", str(d)])
    assert r.exit_code == 2
    assert [ln for ln in r.output.splitlines() if ln] == [
        ln for ln in r.output.splitlines() if ln.startswith("Error:") and "shard-00000.h5" in ln
    ]
    r = runner.invoke(main, ["generate", "--out", str(tmp_path / "x"), "--steps", "9-2"])
    assert r.exit_code == 2 and "--steps" in r.output


def test_no_scene_is_drawn_twice_for_one_manual(monkeypatch):
    """The assembler's shape before step k + 1 is step k's manual image, and an all-correct
    answer's render is the step's image: the renderer answers both from the frame it keeps
    (`reuse`), so generation draws no multi-part scene twice, with the same records."""
    from legoeca.render import Renderer
    from legoeca.render.renderer import _scene_key

    config = tiny(assembler="default", manual=ManualConfig(min_steps=4, max_steps=5, image_size=96))
    want = generate_manual_records(config, 0)
    drawn: list = []
    draw = Renderer._draw

    def spy(self, items, camera, *flags):
        if len(items) > 1:
            drawn.append(_scene_key(items, camera))
        return draw(self, items, camera, *flags)

    monkeypatch.setattr(Renderer, "_draw", spy)
    got = generate_manual_records(config, 0)
    steps = len(got.steps)
    assert len(drawn) == len(set(drawn))
    # each step image once, and at most one erroneous render per kept example
    assert len(drawn) <= steps + sum(len(s.examples) for s in got.steps)
    assert [s.image.tobytes() for s in got.steps] == [s.image.tobytes() for s in want.steps]
    assert [[e.render.tobytes() for e in s.examples] for s in got.steps] == [
        [e.render.tobytes() for e in s.examples] for s in want.steps
    ]


def test_an_exact_answer_renders_as_the_manual_image():
    """Generation stores the step image as the render of an answer whose poses are exactly the
    truth's: drawing that answer gives the same bytes."""
    from legoeca.assembly import Assembly
    from legoeca.manual_records import open_worker
    from legoeca.scene import step_images
    from legoeca.step import Prediction, listed_parts

    config = tiny(manual=ManualConfig(min_steps=3, max_steps=4, image_size=96))
    manual = generate_manual(5, config.manual)
    with open_worker(config) as w:
        shape = Assembly(w.catalog)
        for step, image in zip(manual.steps, step_images(manual, w.renderer), strict=True):
            truth = step.parts
            poses = tuple(p.pose for p in truth)
            pred = Prediction(w, manual.camera, shape, listed_parts(truth), poses)
            assert pred.render().tobytes() == image.tobytes()
            for p in truth:
                shape.add(p, check=False)

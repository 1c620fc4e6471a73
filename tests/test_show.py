"""`legoeca show`: the noisy copy it draws is, bit for bit, the image the assembler was given."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from legoeca.assembly import Pose
from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.genconfig import GenerateConfig
from legoeca.generate import run_generate
from legoeca.manual import ManualConfig
from legoeca.noise import NoiseConfig
from legoeca.shards import open_dataset
from legoeca.show import noisy_copy, top_images

SEEN = "LEGOECA_TEST_SEEN_DIR"


def _digest(image: np.ndarray) -> str:
    return hashlib.sha256(f"{image.shape}{image.dtype}".encode() + image.tobytes()).hexdigest()


class RecordingAssembler:
    """Test-only assembler: notes the sha256 of every image it is given as an empty file in
    $LEGOECA_TEST_SEEN_DIR (works in any worker process), and answers the origin for all."""

    name = "recording-test"

    def __init__(self, renderer) -> None:
        self.seen = Path(os.environ[SEEN])

    def assemble(self, step):
        (self.seen / _digest(step.image)).touch()
        return [Pose(0, 0, 0, k % 4) for k, _ in enumerate(step.parts)]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("show")
    seen = root / "seen"
    seen.mkdir()
    old = os.environ.get(SEEN)
    os.environ[SEEN] = str(seen)
    config = GenerateConfig(
        manuals=2,
        seed=5,
        shard_size=1,
        assembler=f"{RecordingAssembler.__module__}:RecordingAssembler",
        noise=NoiseConfig(sigma_min=20, sigma_max=120, copies_min=2, copies_max=3),
        manual=ManualConfig(min_steps=2, max_steps=3, image_size=64),
        part_crop=16,
    )
    try:
        run_generate(config, root / "data", progress=False, log=lambda m: None)
    finally:
        if old is None:
            del os.environ[SEEN]
        else:
            os.environ[SEEN] = old
    return root / "data", {p.name for p in seen.iterdir()}


def test_noisy_copy_is_the_image_the_assembler_saw(dataset):
    folder, seen = dataset
    reader = open_dataset(folder)
    noise = NoiseConfig.from_dict(reader.manifest.config["noise"])
    examples = list(reader.examples())
    assert len(examples) >= 4
    drawn = {}
    for ex in examples:
        image = noisy_copy(ex, noise)
        assert image.dtype == np.uint8 and image.shape == ex.manual_image().shape
        assert not np.array_equal(image, ex.manual_image())
        assert _digest(image) in seen, (ex.manual_index, ex.step, ex.copy)
        drawn[(ex.manual_index, ex.step, ex.copy)] = _digest(image)
    assert len(set(drawn.values())) == len(drawn)  # each example its own copy


def test_a_noise_config_that_does_not_redraw_the_example_is_refused(dataset):
    folder, _ = dataset
    ex = next(open_dataset(folder).examples())
    with pytest.raises(UserError, match="noise config redraws"):
        noisy_copy(ex, NoiseConfig(sigma_min=1, sigma_max=2))


def test_show_draws_the_clean_image_the_noisy_copy_and_the_result(dataset, tmp_path):
    folder, _ = dataset
    reader = open_dataset(folder)
    ex = list(reader.examples())[1]
    titles, images = zip(*top_images(reader, ex), strict=True)
    assert "clean" in titles[0] and "noisy" in titles[1] and "result" in titles[2]
    assert np.array_equal(images[0], ex.manual_image())
    assert np.array_equal(
        images[1], noisy_copy(ex, NoiseConfig.from_dict(reader.manifest.config["noise"]))
    )
    assert np.array_equal(images[2], ex.render())
    png = tmp_path / "ex.png"
    result = CliRunner().invoke(main, ["show", str(folder), "--example", "1", "--out", str(png)])
    assert result.exit_code == 0, result.output
    picture = np.asarray(Image.open(png).convert("RGB"))
    assert picture.shape[1] > picture.shape[0] > 300


def test_per_manual_noise_gives_each_manual_one_sigma_and_show_redraws_it(tmp_path, monkeypatch):
    (tmp_path / "seen").mkdir()
    monkeypatch.setenv(SEEN, str(tmp_path / "seen"))
    noise = NoiseConfig(sigma_min=5, sigma_max=150, copies_min=2, copies_max=2, per="manual")
    config = GenerateConfig(
        manuals=3,
        seed=8,
        shard_size=1,
        assembler=f"{RecordingAssembler.__module__}:RecordingAssembler",
        noise=noise,
        manual=ManualConfig(min_steps=2, max_steps=2, image_size=64),
        part_crop=16,
    )
    run_generate(config, tmp_path / "data", progress=False, log=lambda m: None)
    seen = {p.name for p in (tmp_path / "seen").iterdir()}
    reader = open_dataset(tmp_path / "data")
    assert NoiseConfig.from_dict(reader.manifest.config["noise"]) == noise
    sigmas: dict[int, set[float]] = {}
    for ex in reader.examples():
        sigmas.setdefault(ex.manual_index, set()).add(ex.noise["sigma"])
        assert _digest(noisy_copy(ex, noise)) in seen  # the very image the assembler saw
    assert all(len(s) == 1 for s in sigmas.values()), sigmas  # one sigma per manual
    assert len({s.pop() for s in sigmas.values()}) == len(sigmas)  # drawn per manual

"""Noise models: float Gaussian (clipped, sigma as asked) and the reference's uint8 wrap bug."""

import numpy as np
import pytest
from click.testing import CliRunner

from legoeca.cli import main
from legoeca.errors import UserError
from legoeca.noise import NoiseConfig, add_noise, apply_noise


def gray(value=128, size=256):
    return np.full((size, size, 3), value, np.uint8)


def test_gaussian_std_matches_sigma_and_stays_in_range():
    rng = np.random.default_rng(0)
    out = add_noise(gray(), rng, "gaussian", 20.0)
    assert out.dtype == np.uint8 and out.shape == (256, 256, 3)
    d = out.astype(float) - 128
    assert abs(d.std() - 20.0) < 0.3
    assert abs(d.mean()) < 0.2


def test_gaussian_clips_instead_of_wrapping():
    rng = np.random.default_rng(1)
    white = add_noise(gray(255), rng, "gaussian", 10.0)
    black = add_noise(gray(0), rng, "gaussian", 10.0)
    assert (white < 200).mean() == 0  # positive noise on white saturates, never wraps to 0
    assert (black > 60).mean() == 0
    assert (white == 255).mean() > 0.45 and (black == 0).mean() > 0.45


def test_scanet_uint8_wraps_negative_samples_to_white():
    rng = np.random.default_rng(2)
    out = add_noise(gray(128), rng, "scanet-uint8", 10.0)
    white = (out >= 250).mean()
    assert 0.4 < white < 0.6  # every negative sample turns the value (nearly) white
    gauss = add_noise(gray(128), np.random.default_rng(2), "gaussian", 10.0)
    assert (gauss >= 250).mean() == 0


def test_apply_noise_records_params_and_is_seeded():
    cfg = NoiseConfig(sigma_min=5, sigma_max=50, mean=1.5)
    a, pa = apply_noise(gray(), np.random.default_rng(3), cfg)
    b, pb = apply_noise(gray(), np.random.default_rng(3), cfg)
    assert np.array_equal(a, b) and pa == pb
    assert pa["model"] == "gaussian" and 5 <= pa["sigma"] <= 50 and pa["mean"] == 1.5


def test_levels_and_copies():
    cfg = NoiseConfig.parse("gaussian:sigma=10/20/40,copies=2-4")
    rng = np.random.default_rng(4)
    assert {cfg.sample_sigma(rng) for _ in range(200)} == {10.0, 20.0, 40.0}
    assert {cfg.sample_copies(rng) for _ in range(200)} == {2, 3, 4}


@pytest.mark.parametrize(
    "text,expect",
    [
        ("gaussian", NoiseConfig()),
        ("gaussian:sigma=10-80", NoiseConfig(sigma_min=10, sigma_max=80)),
        ("gaussian:sigma=30", NoiseConfig(sigma_min=30, sigma_max=30)),
        (
            "scanet-uint8:sigma=5-9,mean=-2,copies=4",
            NoiseConfig("scanet-uint8", 5, 9, mean=-2, copies_min=4, copies_max=4),
        ),
        ("gaussian:sigma=0-90,per=manual", NoiseConfig(sigma_min=0, sigma_max=90, per="manual")),
        ("gaussian:sigma=30,per=step", NoiseConfig(sigma_min=30, sigma_max=30)),
    ],
)
def test_parse(text, expect):
    assert NoiseConfig.parse(text) == expect
    assert NoiseConfig.from_dict(expect.to_dict()) == expect


@pytest.mark.parametrize(
    "text",
    [
        "salt",
        "gaussian:sigma=x",
        "gaussian:sigma=80-10",
        "gaussian:sigma",
        "gaussian:bogus=1",
        "gaussian:copies=0",
        "gaussian:sigma=-5",
        "gaussian:per=page",
    ],
)
def test_parse_rejects_bad_text_naming_it(text):
    with pytest.raises(UserError, match="--noise"):
        NoiseConfig.parse(text)


def test_cli_bad_noise_is_exit_2_and_one_line(tmp_path):
    result = CliRunner().invoke(
        main,
        ["generate", "--manuals", "1", "--out", str(tmp_path), "--noise", "gaussian:sigma=abc"],
    )
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: --noise 'gaussian:sigma=abc'")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("sigma, mean", [(0.0, 0.0), (3.3, 0.0), (40.0, -7.5), (180.0, 12.0)])
def test_gaussian_equals_its_numpy_definition_bit_for_bit(sigma, mean):
    """The compiled one-pass noise is the numpy expression: z * sigma + mean, added in
    float32, rounded half to even, clipped to 0..255."""
    img = np.random.default_rng(1).integers(0, 256, (37, 53, 3)).astype(np.uint8)
    got = add_noise(img, np.random.default_rng(9), "gaussian", sigma, mean)
    z = np.random.default_rng(9).standard_normal(img.shape, dtype=np.float32)
    noise = z * np.float32(sigma) + np.float32(mean)
    want = np.clip(np.rint(img.astype(np.float32) + noise), 0, 255).astype(np.uint8)
    assert got.dtype == np.uint8 and np.array_equal(got, want)


def test_per_step_configs_keep_their_dict_and_per_manual_records_it():
    """Configs of datasets made before `per` existed keep their bytes (and config hashes)."""
    assert "per" not in NoiseConfig(sigma_min=3, sigma_max=9).to_dict()
    d = NoiseConfig.parse("gaussian:sigma=0-90,per=manual").to_dict()
    assert d["per"] == "manual"
    assert NoiseConfig.from_dict(d).per == "manual"


def test_for_manual_fixes_one_draw_and_leaves_per_step_noise_alone():
    step = NoiseConfig(sigma_min=0, sigma_max=90)
    assert step.for_manual(np.random.default_rng(0)) is step
    manual = NoiseConfig(sigma_min=0, sigma_max=90, per="manual", copies_min=2, copies_max=4)
    fixed = manual.for_manual(np.random.default_rng(5))
    s = manual.sample_sigma(np.random.default_rng(5))
    assert fixed == NoiseConfig(sigma_min=s, sigma_max=s, copies_min=2, copies_max=4)
    # every image of the manual then gets that sigma, and the same pixels as a fixed config
    for k in range(3):
        img, params = apply_noise(gray(), np.random.default_rng(k), fixed)
        assert params["sigma"] == s
        plain, _ = apply_noise(
            gray(), np.random.default_rng(k), NoiseConfig(sigma_min=s, sigma_max=s)
        )
        assert np.array_equal(img, plain)
    levels = NoiseConfig.parse("gaussian:sigma=10/70,per=manual")
    draws = {levels.for_manual(np.random.default_rng(i)).sigma_min for i in range(40)}
    assert draws == {10.0, 70.0}


@pytest.mark.parametrize(
    "text", ["gaussian:sigma=0/250,copies=2,per=manual", "gaussian:sigma=5-9,mean=-2,copies=3-5"]
)
def test_the_card_writes_a_noise_text_that_reads_back(text):
    from legoeca.genconfig import noise_text

    config = NoiseConfig.parse(text)
    assert NoiseConfig.parse(noise_text(config.to_dict())) == config


def test_zero_sigma_gives_the_noise_models_own_pixels():
    """apply_noise copies the image for gaussian sigma 0, mean 0 without drawing the noise:
    the pixels add_noise would give; a mean or another sigma still draws."""
    image = np.random.default_rng(5).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    clean = NoiseConfig.parse("gaussian:sigma=0")
    got, params = apply_noise(image, np.random.default_rng(6), clean)
    assert params["sigma"] == 0 and got is not image
    assert np.array_equal(got, add_noise(image, np.random.default_rng(6), "gaussian", 0.0))
    assert np.array_equal(got, image)
    shifted = NoiseConfig.parse("gaussian:sigma=0,mean=3")
    assert not np.array_equal(apply_noise(image, np.random.default_rng(6), shifted)[0], image)

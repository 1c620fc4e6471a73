"""Noise added to the manual image before the assembler sees it (docs/reference/conventions.md §6).

Two models:
- `gaussian` (default): Gaussian noise drawn in floating point, added, rounded and clipped
  to 0..255. This is what the paper describes.
- `scanet-uint8`: the reference code's bug, kept only to reproduce its data. The float noise
  is cast to uint8 *before* it is added, so a negative sample -s wraps to 256 - s; the
  addition then saturates at 255 (as `cv2.add` does), so every pixel that drew a negative
  sample turns (nearly) white: salt noise rather than Gaussian noise. The wrap is done
  explicitly (floor modulo 256) because numpy's float-to-uint8 cast of negative values is
  platform dependent.

Sigma is drawn for each image (``per=step``, the default) or once for a whole manual
(``per=manual``: every image of the manual shares that sigma, as the pages of one printed or
scanned manual share its quality; `NoiseConfig.for_manual`). Sigma and mean are in 0..255
intensity units. Each example records its parameters
(`model`, `sigma`, `mean`). The default sigma distribution lives in `DEFAULT_SIGMA` below:
change it there (or pass `--noise`) to tune the dataset's error mix.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numba
import numpy as np

from .errors import UserError

MODELS = ("gaussian", "scanet-uint8")
PER = ("step", "manual")  # what one sigma draw covers: one image, or every image of a manual
# The one place to tune the default noise: sigma drawn uniformly from this range (0..255 units).
DEFAULT_SIGMA = (100.0, 180.0)  # docs/models/default-assembler.md, "Error mix"
DEFAULT_MEAN = 0.0
DEFAULT_COPIES = (3, 5)
MAX_COPIES = 100  # noisy copies of one step image at most


@dataclass(frozen=True)
class NoiseConfig:
    """How noisy copies of a manual image are made: model, sigma distribution, mean, copies.

    Sigma is uniform over [sigma_min, sigma_max], or, when `levels` is given, one of the
    levels with equal probability; drawn per image, or once per manual when `per` is
    "manual". `copies_min..copies_max` noisy copies per step (inclusive).
    """

    model: str = "gaussian"
    sigma_min: float = DEFAULT_SIGMA[0]
    sigma_max: float = DEFAULT_SIGMA[1]
    levels: tuple[float, ...] | None = None
    mean: float = DEFAULT_MEAN
    copies_min: int = DEFAULT_COPIES[0]
    copies_max: int = DEFAULT_COPIES[1]
    per: str = "step"

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise UserError(f"noise model {self.model!r} is not one of {', '.join(MODELS)}")
        if self.per not in PER:
            raise UserError(f"noise per {self.per!r} is not one of {', '.join(PER)}")
        if not all(math.isfinite(v) for v in (self.sigma_min, self.sigma_max, self.mean)):
            raise UserError(
                f"noise sigma {self.sigma_min}-{self.sigma_max} and mean {self.mean} must be finite"
            )
        if not 0 <= self.sigma_min <= self.sigma_max:
            raise UserError(
                f"noise sigma range {self.sigma_min}-{self.sigma_max} must satisfy 0 <= min <= max"
            )
        if self.levels is not None:
            object.__setattr__(self, "levels", tuple(float(v) for v in self.levels))
            lv = self.levels
            if not lv or min(lv) < 0 or not all(map(math.isfinite, lv)):
                raise UserError(f"noise sigma levels {list(lv)} must be finite and non-negative")
        if not 1 <= self.copies_min <= self.copies_max <= MAX_COPIES:
            raise UserError(
                f"noise copies {self.copies_min}-{self.copies_max} must satisfy "
                f"1 <= min <= max <= {MAX_COPIES}"
            )

    @classmethod
    def parse(cls, text: str) -> NoiseConfig:
        """`MODEL[:key=value,...]`, keys `sigma` (A, A-B or A/B/C), `mean`, `copies` (A or A-B),
        `per` (step or manual).

        Examples: `gaussian`, `gaussian:sigma=10-80`, `gaussian:sigma=20/40/60,copies=3-5`,
        `gaussian:sigma=0-90,per=manual`, `scanet-uint8:sigma=30`. A bad value raises
        UserError naming it.
        """
        model, _, rest = text.strip().partition(":")
        if model not in MODELS:
            raise UserError(f"--noise {text!r}: model {model!r} is not one of {', '.join(MODELS)}")
        kw: dict = {"model": model}
        for item in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, value = item.partition("=")
            try:
                if not eq:
                    raise ValueError
                if key == "sigma":
                    if "/" in value:
                        kw["levels"] = tuple(float(v) for v in value.split("/"))
                    else:
                        lo, hi = _range(value, float)
                        kw["sigma_min"], kw["sigma_max"] = lo, hi
                elif key == "mean":
                    kw["mean"] = float(value)
                elif key == "copies":
                    kw["copies_min"], kw["copies_max"] = _range(value, int)
                elif key == "per":
                    kw["per"] = value
                else:
                    raise UserError(
                        f"--noise {text!r}: unknown key {key!r} (use sigma, mean, copies, per)"
                    )
            except ValueError:
                raise UserError(f"--noise {text!r}: bad value in {item!r}") from None
        try:
            return cls(**kw)
        except UserError as exc:
            raise UserError(f"--noise {text!r}: {exc}") from None

    def to_dict(self) -> dict:
        """The fields as plain values; `per` only when it is not "step", so the configs of
        datasets made before it existed keep their bytes (and their hashes)."""
        d = asdict(self)
        d["levels"] = None if self.levels is None else list(self.levels)
        if self.per == "step":
            del d["per"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> NoiseConfig:
        d = dict(d)
        if d.get("levels") is not None:
            d["levels"] = tuple(d["levels"])
        return cls(**d)

    def sample_sigma(self, rng: np.random.Generator) -> float:
        """One sigma from the configured distribution."""
        if self.levels is not None:
            return float(self.levels[int(rng.integers(len(self.levels)))])
        return float(rng.uniform(self.sigma_min, self.sigma_max))

    @property
    def fixed_sigma(self) -> float | None:
        """The one sigma every image gets, or None when each image draws its own."""
        one = self.levels is None and self.sigma_min == self.sigma_max
        return self.sigma_min if one else None

    def for_manual(self, rng: np.random.Generator) -> NoiseConfig:
        """The noise of one generated manual's images: this config when sigma is drawn per
        image; with `per=manual`, the config whose sigma is fixed at one draw from `rng` (the
        manual's own stream, legoeca.seeds), which every image of the manual then shares."""
        if self.per == "step":
            return self
        return self.fixed(self.sample_sigma(rng))

    def at_quantile(self, q: float) -> NoiseConfig:
        """The config fixed at the sigma of quantile `q` in [0, 1) of this distribution (the
        benchmark's stratified per-manual draw, benchmark.setwise.manual_noises)."""
        if self.levels is not None:
            return self.fixed(self.levels[min(int(q * len(self.levels)), len(self.levels) - 1)])
        return self.fixed(self.sigma_min + (self.sigma_max - self.sigma_min) * q)

    def fixed(self, sigma: float) -> NoiseConfig:
        """This config with its sigma fixed at `sigma`, drawn per image (the same pixels as
        `--noise MODEL:sigma=SIGMA` with this mean and these copies)."""
        return replace(self, sigma_min=sigma, sigma_max=sigma, levels=None, per="step")

    def sample_copies(self, rng: np.random.Generator) -> int:
        """How many noisy copies of one step image to make."""
        return int(rng.integers(self.copies_min, self.copies_max + 1))


def _range(value: str, kind):
    """`A` or `A-B` -> (A, B) of the given type (a leading minus is a sign, not a range)."""
    head, sep, tail = value[1:].partition("-")
    if sep:
        return kind(value[0] + head), kind(tail)
    v = kind(value)
    return v, v


def add_noise(
    image: np.ndarray, rng: np.random.Generator, model: str, sigma: float, mean: float = 0.0
) -> np.ndarray:
    """The uint8 image with noise of the given model, sigma and mean added (same shape)."""
    if image.dtype != np.uint8:
        raise ValueError(f"add_noise expects a uint8 image, got {image.dtype}")
    if model == "gaussian":
        z = rng.standard_normal(image.shape, dtype=np.float32)
        out = np.empty(image.shape, np.uint8)
        _add_gaussian(np.ascontiguousarray(image).ravel(), z.ravel(), sigma, mean, out.ravel())
        return out
    noise = rng.standard_normal(image.shape, dtype=np.float32) * np.float32(sigma)
    noise += np.float32(mean)
    if model == "scanet-uint8":
        wrapped = np.mod(np.floor(noise), 256.0).astype(np.int16)  # the uint8 cast of the bug
        return np.clip(image.astype(np.int16) + wrapped, 0, 255).astype(np.uint8)
    raise ValueError(f"unknown noise model {model!r}")


@numba.njit(cache=True, nogil=True)
def _add_gaussian(image, z, sigma, mean, out):  # pragma: no cover - compiled
    """out = clip(rint(image + (z * sigma + mean)), 0, 255) in float32, one pass: the same
    float32 operations, in the same order, as the numpy expression it replaces."""
    s, m = np.float32(sigma), np.float32(mean)
    for i in range(image.size):
        v = np.rint(np.float32(image[i]) + (z[i] * s + m))
        out[i] = np.uint8(min(max(v, np.float32(0.0)), np.float32(255.0)))


def apply_noise(
    image: np.ndarray, rng: np.random.Generator, config: NoiseConfig
) -> tuple[np.ndarray, dict]:
    """Draw a sigma from the config, add that noise; return the noisy image and its params.

    Gaussian noise of sigma 0 and mean 0 adds exactly 0 to every pixel, so the image is
    copied without drawing the noise: the same pixels, but ``rng`` then stands where the sigma
    draw left it (every caller gives each image a stream of its own, legoeca.seeds)."""
    sigma = config.sample_sigma(rng)
    if config.model == "gaussian" and sigma == 0 and config.mean == 0 and image.dtype == np.uint8:
        noisy = image.copy()
    else:
        noisy = add_noise(image, rng, config.model, sigma, config.mean)
    return noisy, {"model": config.model, "sigma": sigma, "mean": float(config.mean)}

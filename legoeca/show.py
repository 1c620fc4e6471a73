"""One picture of one example, for a person to check: the clean manual image, the noisy copy the
assembler saw, the erroneous render, and each predicted part with its label (status coloured)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import UserError
from .noise import NoiseConfig, apply_noise
from .seeds import manual_sigma_rng, noise_rng
from .shards import DatasetReader, Example, open_dataset

STATUS_COLORS = {
    "correct": "#1a9850",
    "position": "#f46d43",
    "rotation": "#7b3294",
    "both": "#d73027",
}


def find_example(reader: DatasetReader, index: int) -> Example:
    """Example number `index` of the dataset, counting over all shards in order."""
    total = reader.manifest.examples
    if not 0 <= index < total:
        raise UserError(f"--example {index}: the dataset has {total} examples (0-{total - 1})")
    for i, ex in enumerate(reader.examples()):
        if i == index:
            return ex
    raise UserError(f"--example {index}: not found in {reader.folder}")


def noisy_copy(ex: Example, noise: NoiseConfig) -> np.ndarray:
    """The noisy manual image the assembler saw for `ex`, redrawn from the same noise stream
    generation used (docs/reference/shards.md, "Seeds and splits": the noise parameters reproduce
    the copy)."""
    noise = noise.for_manual(manual_sigma_rng(ex.manual_seed))  # per=manual: one sigma
    image, params = apply_noise(
        ex.manual_image(), noise_rng(ex.manual_seed, ex.step, ex.copy), noise
    )
    if params != ex.noise:
        raise UserError(
            f"manual {ex.manual_index} step {ex.step} copy {ex.copy}: the dataset's noise config "
            f"redraws {params}, but the example records {ex.noise}"
        )
    return image


def _pose(p) -> str:
    return f"({p.x:g}, {p.y}, {p.z:g}) yaw {p.yaw * 90}°"


def top_images(reader: DatasetReader, ex: Example) -> list[tuple[str, np.ndarray]]:
    """The picture's top row, (title, image): clean manual image, noisy copy, result."""
    noisy = noisy_copy(ex, NoiseConfig.from_dict(reader.manifest.config["noise"]))
    return [
        ("manual image (clean)", ex.manual_image()),
        (f"noisy copy the assembler saw (σ={ex.noise['sigma']:.1f})", noisy),
        ("assembler's result", ex.render()),
    ]


def show_example(folder: Path | str, index: int, out: Path | str) -> Path:
    """Draw example `index` of the dataset in `folder` to the PNG `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reader = open_dataset(folder)
    ex = find_example(reader, index)
    top = top_images(reader, ex)
    parts = ex.part_images()
    n = len(parts)
    cols = max(n, len(top))
    fig = plt.figure(figsize=(2.6 * cols, 2.6 * cols / 3 + 3.4), dpi=100)
    grid = fig.add_gridspec(2, 3 * cols, height_ratios=[cols / 3, 1.25])
    for j, (title, img) in enumerate(top):
        ax = fig.add_subplot(grid[0, j * cols : (j + 1) * cols])
        ax.imshow(img)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    for i in range(n):
        ax = fig.add_subplot(grid[1, 3 * i : 3 * i + 3])
        ax.imshow(parts[i])
        color = STATUS_COLORS[ex.statuses[i]]
        for spine in ax.spines.values():
            spine.set_edgecolor(color)
            spine.set_linewidth(4)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(
            f"{ex.part_ids[i]} ({ex.part_kinds[i]})\n{ex.statuses[i]}",
            fontsize=9,
            color=color,
            fontweight="bold",
        )
        ax.set_xlabel(f"pred {_pose(ex.predicted[i])}\ntrue {_pose(ex.correct[i])}", fontsize=7)
    verdict = "all correct" if ex.all_correct else "has errors"
    fig.suptitle(
        f"example {index}: manual {ex.manual_index} ({ex.split}), step {ex.step + 1}, "
        f"copy {ex.copy}\nnoise {ex.noise['model']} σ={ex.noise['sigma']:.1f} "
        f"— {n} parts, {verdict}",
        fontsize=11,
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out

"""`legoeca stats`: the distributions of the paper's figure 3, as tables, plots and a summary.

Everything is streamed shard by shard into fixed-size counters, so memory stays flat however
large the dataset is.
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .assembly import STATUSES
from .errors import UserError
from .shards import open_dataset
from .shards.reader import shard_examples, shard_manual_entries
from .shards.validate import check_shard

SHARE_BINS = np.round(np.linspace(0.0, 1.0, 11), 1)  # per-example shares, to the nearest 0.1
SIGMA_BIN = 10.0  # width of the noise-level bins of the error mix
LABELS = {
    "correct": "Correct",
    "position": "Position error",
    "rotation": "Rotation error",
    "both": "Position & rotation",
}
COLORS = {"correct": "#4C9A2A", "position": "#E8A33D", "rotation": "#3C7DC4", "both": "#C8403A"}


@dataclass
class DatasetStats:
    """Counters over a dataset: examples, parts by status, steps, and the error mix."""

    manuals: int = 0
    steps: int = 0
    examples: int = 0
    all_correct: int = 0
    shards_read: list[str] = field(default_factory=list)
    shards_skipped: dict[str, str] = field(default_factory=dict)
    status_parts: Counter = field(default_factory=Counter)
    share_hist: dict[str, np.ndarray] = field(
        default_factory=lambda: {s: np.zeros(len(SHARE_BINS), dtype=np.int64) for s in STATUSES}
    )
    steps_per_manual: Counter = field(default_factory=Counter)
    parts_per_step: Counter = field(default_factory=Counter)
    splits: Counter = field(default_factory=Counter)
    by_kind: dict[str, Counter] = field(default_factory=lambda: defaultdict(Counter))
    by_noise: dict[float, Counter] = field(default_factory=lambda: defaultdict(Counter))

    def add_example(
        self, statuses: tuple[str, ...], kinds: tuple[str, ...], sigma: float, all_correct: bool
    ) -> None:
        self.examples += 1
        self.all_correct += int(all_correct)
        n = len(statuses)
        counts = Counter(statuses)
        for s in STATUSES:
            share = counts[s] / n if n else 0.0
            self.share_hist[s][int(round(share * 10))] += 1
        self.status_parts.update(statuses)
        for s, k in zip(statuses, kinds, strict=True):
            self.by_kind[k][s] += 1
        self.by_noise[float(np.floor(sigma / SIGMA_BIN) * SIGMA_BIN)].update(statuses)

    def add_manual(self, n_steps: int, parts_per_step: list[int], split: str) -> None:
        self.manuals += 1
        self.steps += n_steps
        self.steps_per_manual[n_steps] += 1
        self.parts_per_step.update(parts_per_step)
        self.splits[split] += 1

    @property
    def status_share(self) -> dict[str, float]:
        total = sum(self.status_parts.values())
        return {s: (self.status_parts[s] / total if total else 0.0) for s in STATUSES}


def _mix(counter: Counter) -> dict:
    total = sum(counter.values())
    return {"parts": total, **{s: (counter[s] / total if total else 0.0) for s in STATUSES}}


def compute_stats(
    folder: Path | str, allow_partial: bool = False, progress: bool = True
) -> DatasetStats:
    """Stream every shard of a dataset into counters; a bad shard is an error naming it unless
    `allow_partial`, which reports on the complete, intact shards only."""
    from tqdm.auto import tqdm

    folder = Path(folder)
    reader = open_dataset(folder)
    manifest = reader.manifest
    if not manifest.complete and not allow_partial:
        raise UserError(
            f"{folder}: incomplete dataset ({len(manifest.shards)} of "
            f"{manifest.shards_total} shards); use --allow-partial to report on "
            "what is complete"
        )
    stats = DatasetStats()
    entries = sorted(manifest.shards, key=lambda s: s.index)
    for entry in tqdm(entries, desc="stats", unit="shard", disable=not progress):
        try:
            check_shard(folder, entry, manifest.schema_version)
        except UserError as exc:
            if not allow_partial:
                raise
            stats.shards_skipped[entry.file] = str(exc)
            continue
        path = folder / entry.file
        for m in shard_manual_entries(path):
            stats.add_manual(len(m.manual.steps), [len(s.parts) for s in m.manual.steps], m.split)
        for ex in shard_examples(path):
            stats.add_example(ex.statuses, ex.part_kinds, ex.noise["sigma"], ex.all_correct)
        stats.shards_read.append(entry.file)
    if not stats.shards_read:
        raise UserError(f"{folder}: no intact shard to report on")
    return stats


# ---------------------------------------------------------------- tables


def fig3a_table(stats: DatasetStats) -> pd.DataFrame:
    """Per-example share of a step's parts in each status: examples per share bin."""
    df = pd.DataFrame({"share": SHARE_BINS})
    for s in STATUSES:
        df[f"{s}_examples"] = stats.share_hist[s]
        df[f"{s}_fraction"] = stats.share_hist[s] / max(stats.examples, 1)
    return df


def fig3b_table(stats: DatasetStats) -> pd.DataFrame:
    """Share of all parts in each status over the whole dataset."""
    share = stats.status_share
    return pd.DataFrame(
        {
            "status": list(STATUSES),
            "parts": [stats.status_parts[s] for s in STATUSES],
            "share": [share[s] for s in STATUSES],
        }
    )


def fig3c_table(stats: DatasetStats) -> pd.DataFrame:
    """Number of manuals by number of steps."""
    steps = sorted(stats.steps_per_manual)
    return pd.DataFrame({"steps": steps, "manuals": [stats.steps_per_manual[n] for n in steps]})


def summary(stats: DatasetStats) -> dict:
    """The machine-readable summary (`summary.json`)."""
    pps = stats.parts_per_step
    n_steps = sum(pps.values())
    return {
        "manuals": stats.manuals,
        "steps": stats.steps,
        "examples": stats.examples,
        "all_correct_examples": stats.all_correct,
        "status_share": stats.status_share,
        "parts_per_step": {
            "mean": (sum(k * v for k, v in pps.items()) / n_steps) if n_steps else 0.0,
            "histogram": {str(k): pps[k] for k in sorted(pps)},
        },
        "splits": {k: stats.splits[k] for k in sorted(stats.splits)},
        "error_mix_by_kind": {k: _mix(stats.by_kind[k]) for k in sorted(stats.by_kind)},
        "error_mix_by_noise": {
            f"{lo:g}-{lo + SIGMA_BIN:g}": _mix(stats.by_noise[lo]) for lo in sorted(stats.by_noise)
        },
        "shards_read": len(stats.shards_read),
        "shards_skipped": stats.shards_skipped,
    }


# ---------------------------------------------------------------- plots


def _figure(width: float = 7.0, height: float = 4.2):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=120)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def plot_fig3a(stats: DatasetStats, path: Path) -> None:
    """Grouped bars: for each share of a step's parts, how many examples have it, per status."""
    fig, ax = _figure(8.0, 4.4)
    width = 0.02
    for i, s in enumerate(STATUSES):
        frac = stats.share_hist[s] / max(stats.examples, 1) * 100
        ax.bar(SHARE_BINS + (i - 1.5) * width, frac, width, label=LABELS[s], color=COLORS[s])
    ax.set_xticks(SHARE_BINS, [f"{v:.0%}" for v in SHARE_BINS])
    ax.set_xlabel("Share of the step's parts in the status (nearest 10 %)")
    ax.set_ylabel("Examples (%)")
    ax.set_title(f"Fig. 3(a): part status per single-step assembly ({stats.examples:,} examples)")
    ax.legend(frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)


def plot_fig3b(stats: DatasetStats, path: Path) -> None:
    """Bars: the share of all parts in each status."""
    fig, ax = _figure(6.0, 4.2)
    share = stats.status_share
    bars = ax.bar(
        [LABELS[s] for s in STATUSES],
        [share[s] * 100 for s in STATUSES],
        color=[COLORS[s] for s in STATUSES],
    )
    for b, s in zip(bars, STATUSES, strict=True):
        ax.annotate(
            f"{share[s]:.1%}\n({stats.status_parts[s]:,})",
            (b.get_x() + b.get_width() / 2, b.get_height()),
            ha="center",
            va="bottom",
            fontsize=8,
        )
    ax.set_ylabel("Parts (%)")
    ax.set_ylim(0, max(share.values()) * 130 + 1)
    ax.set_title(
        f"Fig. 3(b): part status over the dataset ({sum(stats.status_parts.values()):,} parts)"
    )
    ax.tick_params(axis="x", labelsize=8)
    fig.tight_layout()
    fig.savefig(path)


def plot_fig3c(stats: DatasetStats, path: Path) -> None:
    """Bars: the number of manuals with each number of steps."""
    fig, ax = _figure(7.0, 4.2)
    table = fig3c_table(stats)
    from matplotlib.ticker import MaxNLocator

    ax.bar(table["steps"], table["manuals"], color="#5A6C8C")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("Steps per manual")
    ax.set_ylabel("Manuals")
    ax.set_title(f"Fig. 3(c): manuals by number of steps ({stats.manuals:,} manuals)")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)


def write_stats(stats: DatasetStats, out: Path | str) -> dict:
    """Write fig3a/b/c as PNG + CSV and summary.json into `out`; return the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig3a_table(stats).to_csv(out / "fig3a.csv", index=False)
    fig3b_table(stats).to_csv(out / "fig3b.csv", index=False)
    fig3c_table(stats).to_csv(out / "fig3c.csv", index=False)
    plot_fig3a(stats, out / "fig3a.png")
    plot_fig3b(stats, out / "fig3b.png")
    plot_fig3c(stats, out / "fig3c.png")
    result = summary(stats)
    (out / "summary.json").write_text(json.dumps(result, indent=1) + "\n")
    return result


def format_summary(result: dict) -> str:
    """A few lines for the terminal."""
    share = result["status_share"]
    lines = [
        f"{result['manuals']:,} manuals, {result['steps']:,} steps, {result['examples']:,} "
        f"examples ({result['all_correct_examples']:,} all correct); "
        f"{result['parts_per_step']['mean']:.2f} parts per step",
        "status share: " + ", ".join(f"{s} {share[s]:.1%}" for s in STATUSES),
    ]
    if result["shards_skipped"]:
        lines.append(
            f"skipped {len(result['shards_skipped'])} bad shard(s): "
            + "; ".join(result["shards_skipped"].values())
        )
    return "\n".join(lines)

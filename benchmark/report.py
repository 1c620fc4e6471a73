"""Reports of legoeca-bench: the Table 1 text table, results.json, per-manual CSV, confusion PNG,
and :func:`write_run`, which writes them all into a run's folder (:mod:`benchmark.runfolder`).

Everything here formats what :mod:`benchmark.metrics` computed; nothing is scored here except
the per-manual breakdown, which reuses the metric functions manual by manual.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import math
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.metrics import (
    STATUSES,
    component_accuracy,
    mtc,
    step_accuracy,
)
from benchmark.runfolder import CONFUSION, PER_MANUAL, PER_PART, PICTURES, RESULTS, ManualSource
from benchmark.tracks import DEFAULT_TRACK
from legoeca import atomic

METRIC_KEYS: tuple[str, ...] = ("component_acc", "step_acc", "mtc", "cr", "mpr", "cd")

RESULT_KEYS: tuple[str, ...] = ("metrics", "config", "seed", "versions", "git", "metrics_version")

#: Axis labels of the confusion matrix, as in the paper's figure 8.
STATUS_LABELS: dict[str, str] = {
    "correct": "Correct",
    "position": "Position",
    "rotation": "Rotation",
    "both": "P&R",
}

# (header, metric key, multiplier): fractions are printed as percentages, CD as given (x 1e5).
TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("Comp. Acc. %", "component_acc", 100.0),
    ("Step Acc. %", "step_acc", 100.0),
    ("MTC %", "mtc", 100.0),
    ("CR %", "cr", 100.0),
    ("MPR %", "mpr", 100.0),
    ("CD x1e5", "cd", 1.0),
)


# --------------------------------------------------------------------------- text table


def format_table(metrics: dict, title: str, corrector: str = "corrector") -> str:
    """Render ``{"assembler": M, "corrected": M}`` as a Table-1-like text table for a terminal.

    Rows are "Assembler" and "+ <corrector>"; columns Comp. Acc. %, Step Acc. %, MTC %, CR %,
    MPR % (fractions shown x 100, two decimals) and CD x1e5 (shown as given); ``None`` is "-".
    """
    rows = [("Assembler", metrics["assembler"]), (f"+ {corrector}", metrics["corrected"])]
    cells = [
        [name] + [_cell(m.get(key), mult) for _, key, mult in TABLE_COLUMNS] for name, m in rows
    ]
    header = ["Method"] + [h for h, _, _ in TABLE_COLUMNS]
    widths = [max(len(r[i]) for r in [header, *cells]) for i in range(len(header))]

    def line(values: list[str]) -> str:
        first = values[0].ljust(widths[0])
        rest = [v.rjust(w) for v, w in zip(values[1:], widths[1:], strict=True)]
        return "  ".join([first, *rest])

    body = [line(header), "  ".join("-" * w for w in widths), *(line(c) for c in cells)]
    rule = "=" * len(body[0])
    return "\n".join([title, rule, *body, rule])


def _cell(value: float | None, mult: float) -> str:
    """Format one table cell: '-' for a missing value, else two decimals."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value * mult:.2f}"


def table_title(name: str, df: pd.DataFrame, track: str = DEFAULT_TRACK) -> str:
    """The title line of the Table 1 printout (the same online and offline)."""
    return (
        f"legoeca-bench: {name} on track {track}, {df['manual'].nunique()} manuals, "
        f"{df.groupby(['manual', 'step']).ngroups} steps, {len(df)} parts"
    )


# --------------------------------------------------------------------------- results.json


def write_results_json(
    path: str | Path,
    metrics: dict,
    config: Any,
    seed: Any,
    versions: dict,
    git: dict | None,
    metrics_version: str,
) -> None:
    """Write results.json with exactly the keys metrics, config, seed, versions, git,
    metrics_version, so that every score carries what is needed to reproduce it.

    ``metrics`` must be ``{"assembler": M, "corrected": M}`` with the keys of
    :data:`METRIC_KEYS`. Non-finite numbers are refused (``ValueError``) rather than written
    as invalid JSON. numpy scalars and arrays and ``Path`` objects are converted. The file is
    written to a temporary name and renamed, so a failed write leaves no partial file.
    """
    if set(metrics) != {"assembler", "corrected"}:
        raise ValueError(f"metrics must have keys 'assembler' and 'corrected', got {list(metrics)}")
    for row, m in metrics.items():
        if set(m) != set(METRIC_KEYS):
            raise ValueError(f"metrics[{row!r}] must have keys {METRIC_KEYS}, got {list(m)}")
    payload = {
        "metrics": {row: {k: metrics[row][k] for k in METRIC_KEYS} for row in metrics},
        "config": config,
        "seed": seed,
        "versions": versions,
        "git": git,
        "metrics_version": metrics_version,
    }
    text = json.dumps(_jsonable(payload), indent=2, allow_nan=False) + "\n"
    atomic.write_text(path, text, mkdir=True)


def _jsonable(obj: Any) -> Any:
    """Convert numpy values, tuples and paths to plain JSON types; refuse non-finite floats."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"results.json cannot hold the non-finite number {obj!r}")
    return obj


def collect_versions() -> dict:
    """Versions of python, numpy, legoeca (and torch when installed) for results.json.

    torch's version is read from its installed metadata, not by importing it (slow); a
    package that is not installed gives ``None`` (torch is then left out).
    """
    versions: dict[str, str | None] = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "legoeca": _dist_version("legoeca"),
    }
    if importlib.util.find_spec("torch") is not None:
        versions["torch"] = _dist_version("torch")
    return versions


def _dist_version(name: str) -> str | None:
    """Installed distribution version of ``name``, or None when it is not installed."""
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def git_describe(path: str | Path | None = None) -> dict | None:
    """Commit and dirty flag of the checkout holding ``path`` (default: this package's).

    Returns ``{"commit": sha, "dirty": bool}``; ``dirty`` follows ``git describe --dirty``:
    changes to tracked files (staged or not) count, untracked files do not. In a repository
    with no commit yet, ``commit`` is ``None`` and ``dirty`` is ``True`` (nothing is recorded).
    Returns ``None`` outside git or when git is unavailable; never raises.
    """
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        if where.is_file():
            where = where.parent

        def git(*args: str) -> subprocess.CompletedProcess:
            return subprocess.run(
                ["git", "-C", str(where), *args],
                capture_output=True,
                text=True,
                timeout=10,
                check=False,
            )

        inside = git("rev-parse", "--is-inside-work-tree")
        if inside.returncode != 0 or inside.stdout.strip() != "true":
            return None
        head = git("rev-parse", "--verify", "--quiet", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": True}
        status = git("status", "--porcelain", "--untracked-files=no")
        dirty = status.returncode != 0 or bool(status.stdout.strip())
        return {"commit": head.stdout.strip(), "dirty": dirty}
    except Exception:  # provenance must never break a benchmark run
        return None


# --------------------------------------------------------------------------- per manual


PER_MANUAL_COLUMNS: list[str] = [
    "manual",
    "steps",
    "parts",
    "asm_component_acc",
    "cor_component_acc",
    "asm_step_acc",
    "cor_step_acc",
    "asm_mtc",
    "cor_mtc",
]


def per_manual_table(df: pd.DataFrame) -> pd.DataFrame:
    """One row per manual (steps, parts, component/step accuracy and MTC before and after
    correction), to see which manuals drive the totals.

    Values are fractions in [0, 1], computed with the same functions as the totals; per manual
    MTC equals 1 - step accuracy. Rows are sorted by manual. The ``asm_*`` columns score the
    assembler row's chain (:func:`benchmark.chains.row_columns`), the ``cor_*`` ones the
    corrected row's.
    """
    from benchmark.chains import row_columns

    rows = row_columns(df.columns)
    records = []
    for manual, part_rows in df.groupby("manual", sort=True):
        rec: dict[str, Any] = {
            "manual": manual,
            "steps": int(part_rows[["manual", "step"]].drop_duplicates().shape[0]),
            "parts": int(len(part_rows)),
        }
        for prefix, col in (("asm", rows["assembler"]), ("cor", rows["corrected"])):
            rec[f"{prefix}_component_acc"] = component_accuracy(part_rows[col])
            rec[f"{prefix}_step_acc"] = step_accuracy(part_rows, col)
            rec[f"{prefix}_mtc"] = mtc(part_rows, col)
        records.append(rec)
    return pd.DataFrame.from_records(records, columns=PER_MANUAL_COLUMNS)


def write_per_manual_csv(df: pd.DataFrame, path: str | Path) -> pd.DataFrame:
    """Compute :func:`per_manual_table` from the per-part table and write it as CSV."""
    table = per_manual_table(df)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False, float_format="%.6f")
    return table


# --------------------------------------------------------------------------- confusion PNG


def plot_confusion(
    conf: pd.DataFrame, path: str | Path, title: str = "Status confusion matrix"
) -> None:
    """Draw the status confusion matrix like the paper's figure 8 and save it as a PNG.

    Colours are row-normalised (each true status sums to 100 %, so rare classes stay
    visible); each cell shows its count and its row percentage; rows are the true status,
    columns the predicted one, in :data:`STATUSES` order. Uses matplotlib's Agg canvas
    directly (no pyplot, no global backend change).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    conf = conf.reindex(index=list(STATUSES), columns=list(STATUSES), fill_value=0)
    counts = conf.to_numpy(dtype=np.int64)
    totals = counts.sum(axis=1, keepdims=True)
    frac = np.divide(counts, totals, out=np.zeros(counts.shape), where=totals > 0)

    fig = Figure(figsize=(6.4, 5.4), dpi=150, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    image = ax.imshow(frac, cmap="Blues", vmin=0.0, vmax=1.0)
    bar = fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    bar.set_label("share of true status (row-normalised)")
    bar.ax.yaxis.set_major_formatter(lambda v, _pos: f"{v:.0%}")

    labels = [STATUS_LABELS[s] for s in STATUSES]
    ax.set_xticks(range(len(labels)), labels=labels)
    row_labels = [f"{lab}\n(n={int(n):,})" for lab, n in zip(labels, totals[:, 0], strict=True)]
    ax.set_yticks(range(len(labels)), labels=row_labels)
    ax.set_xlabel("Predicted status")
    ax.set_ylabel("True status of the assembler's pose")
    ax.xaxis.set_label_position("top")
    ax.xaxis.tick_top()
    ax.set_title(title, pad=12)
    for i in range(counts.shape[0]):
        for j in range(counts.shape[1]):
            colour = "white" if frac[i, j] > 0.55 else "black"
            ax.text(
                j,
                i,
                f"{counts[i, j]:,}\n{frac[i, j]:.1%}",
                ha="center",
                va="center",
                color=colour,
                fontsize=10,
            )
    ax.set_xticks(np.arange(-0.5, len(labels)), minor=True)
    ax.set_yticks(np.arange(-0.5, len(labels)), minor=True)
    ax.grid(which="minor", color="white", linewidth=1.5)
    ax.tick_params(which="minor", length=0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", bbox_inches="tight", pad_inches=0.15)


# --------------------------------------------------------------------------- a run's outputs


def write_run(
    out: Path,
    results: list,
    manuals: list,
    config: Any,
    source: ManualSource,
    pictures: int,
    step_pictures: str | None = None,
) -> str:
    """Write results.json, per_part.csv, per_manual.csv, confusion.png and ``pictures`` step
    pictures into the run folder ``out`` (``results``: the run's ManualResults, in the order
    of ``manuals``; ``config``: its BenchConfig; ``step_pictures``: the report's rule, kept as
    ``config.step_pictures``, :mod:`benchmark.step_choice`); return the text to print (the
    Table 1 table and where things went)."""
    from benchmark.metrics import METRICS_VERSION, confusion, invalid_corrected_share
    from benchmark.runner import run_metrics

    out.mkdir(parents=True, exist_ok=True)
    df, metrics = run_metrics(results)
    gt_used = any(r.ground_truth_used for r in results)
    cfg = {
        **config.to_dict(),
        "source": source.to_record(manuals),
        "ground_truth_used": gt_used,
        "corrector_isolation": sorted({r.isolation for r in results}),
        "invalid_corrected_share": invalid_corrected_share(df),
        "manuals": len(results),
        "steps": int(df.groupby(["manual", "step"]).ngroups),
        "parts": len(df),
        "cd_averaging": "mean over manuals",
        "assembler_row": "assembler-alone setwise chain (nobody corrects)",
    }
    if step_pictures is not None:
        cfg["step_pictures"] = step_pictures
    write_results_json(
        out / RESULTS,
        metrics,
        cfg,
        config.seed,
        collect_versions(),
        git_describe(),
        METRICS_VERSION,
    )
    df.to_csv(out / PER_PART, index=False)
    per_manual = per_manual_table(df)
    by_id = {r.manual: r for r in results}
    per_manual["asm_cd"] = [by_id[m].cd["assembler"] for m in per_manual["manual"]]
    per_manual["cor_cd"] = [by_id[m].cd["corrected"] for m in per_manual["manual"]]
    per_manual["cpu_seconds"] = [by_id[m].cpu_seconds for m in per_manual["manual"]]
    if any(r.noise_sigma is not None for r in results):  # one sigma per manual (or per run)
        per_manual["noise_sigma"] = [by_id[m].noise_sigma for m in per_manual["manual"]]
    per_manual.to_csv(out / PER_MANUAL, index=False, float_format="%.6f")
    plot_confusion(
        confusion(df),
        out / CONFUSION,
        f"Status confusion: {config.corrector} on {len(results)} manuals",
    )
    drawn = _draw_pictures(out / PICTURES, df, manuals, config.image_size, pictures)
    lines = [
        format_table(metrics, table_title(config.corrector, df, config.track), config.corrector)
    ]
    if gt_used:
        lines.append(
            "NOTE: this corrector read the ground truth (oracle channel): an upper "
            "bound, not a result."
        )
    lines.append(
        f"wrote {out}/{RESULTS}, {PER_PART}, {PER_MANUAL}, {CONFUSION}"
        + (f" and {len(drawn)} pictures in {out}/{PICTURES}" if drawn else "")
    )
    return "\n".join(lines)


def _draw_pictures(folder: Path, df: pd.DataFrame, manuals: list, size: int, n: int) -> list:
    """The figure-9-style pictures of up to ``n`` steps, drawn at the run's image size."""
    if not n:
        return []
    from benchmark.pictures import draw_pictures
    from benchmark.sources import manual_id, with_image_size
    from legoeca.render.renderer import Renderer

    sized = {manual_id(m): with_image_size(m, size) for m in manuals}
    with Renderer(size, size) as renderer:
        return draw_pictures(df, sized, renderer, folder, n)

"""A benchmark run's folder: the names of its outputs, the record of where its manuals came
from, and reading and checking a run (docs/guide/benchmark.md, "Outputs")::

    RUN/results.json    metrics, config (with ``source``, a :class:`ManualSource`), seed, ...
    RUN/per_part.csv    one row per part per step (benchmark.metrics.PER_PART_COLUMNS first)
    RUN/per_manual.csv  one row per manual
    RUN/confusion.png   the status confusion matrix
    RUN/pictures/       figure-9-style step pictures (benchmark.pictures)
    RUN/steps/          every step's thumbnails and their index, the report's inputs
                        (benchmark.steps)
    RUN/report.html     the HTML report (benchmark.html_report)

:func:`benchmark.report.write_run` writes a run; ``legoeca-bench score`` and ``report`` read it
back here. Runs are compared side by side only when they ran on the same manuals with the same
seed and the same track (:func:`check_comparable`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from benchmark.errors import BenchError
from benchmark.metrics import read_per_part
from benchmark.sources import dataset_manuals
from benchmark.tracks import DEFAULT_TRACK, Track, track_of
from legoeca.manual import Manual

RESULTS = "results.json"
PER_PART = "per_part.csv"
PER_MANUAL = "per_manual.csv"
CONFUSION = "confusion.png"
PICTURES = "pictures"
STEPS = "steps"
REPORT = "report.html"
#: generated manuals when neither ``--data`` nor ``--manuals`` is given (the paper's test size)
DEFAULT_GENERATED = 150
#: the settings that make a benchmark track: runs compared side by side must share them
TRACK_KEYS: tuple[str, ...] = (
    "track",
    "assembler",
    "noise",
    "corrector_view",
    "image_size",
    "points_per_part",
)


@dataclass(frozen=True)
class ManualSource:
    """Where a run's manuals come from: ``generated`` manuals of the run's track, drawn from
    the run seed with steps ``min_steps``..``max_steps``, or the first ``limit`` manuals
    (all: None) of split ``split`` of the dataset ``data``. results.json keeps it as
    ``config.source`` (:meth:`to_record`, read back by :meth:`from_record`)."""

    data: str | None = None
    split: str = "test"
    limit: int | None = None
    generated: int | None = None
    min_steps: int | None = None
    max_steps: int | None = None

    @classmethod
    def choose(
        cls,
        track: Track,
        data: Path | str | None = None,
        split: str = "test",
        limit: int | None = None,
        n_manuals: int | None = None,
        min_steps: int | None = None,
        max_steps: int | None = None,
    ) -> ManualSource:
        """The source ``legoeca-bench run`` asks for with ``--data/--split/--limit`` or
        ``--manuals/--min-steps/--max-steps`` on ``track``; an option that does not apply is
        a one-line BenchError naming it. The step range is resolved against the track's
        generator, so the record says what was drawn."""
        if data is not None and n_manuals is not None:
            raise BenchError("give either --data DIR or --manuals N, not both")
        if data is not None:
            if not track.datasets:
                raise BenchError(
                    f"--track {track.name} generates its own manuals; --data does not apply"
                )
            if min_steps is not None or max_steps is not None:
                raise BenchError("--min-steps/--max-steps apply to generated manuals only")
            return cls(data=str(data), split=split, limit=limit)
        if limit is not None:
            raise BenchError("--limit applies to --data only (use --manuals N)")
        config = track.generator_config(min_steps, max_steps)
        n = DEFAULT_GENERATED if n_manuals is None else n_manuals
        return cls(generated=n, min_steps=config.min_steps, max_steps=config.max_steps)

    def manuals(self, track: Track, seed: int, workers: int = 1) -> list[Manual]:
        """The manuals themselves, the same when the run is made and when its report draws
        them again: generated from run seed ``seed`` on ``track`` (on ``workers`` processes),
        or read from the dataset."""
        if self.data is not None:
            return dataset_manuals(self.data, self.split, self.limit)
        config = track.generator_config(self.min_steps, self.max_steps)
        return track.generated(int(self.generated or 0), seed, config, workers)

    def to_record(self, manuals: list[Manual]) -> dict:
        """The ``config.source`` of results.json (``manuals``: the run's, in order; the first
        one's seed is recorded for a person to read)."""
        if self.data is not None:
            return {"data": self.data, "split": self.split, "limit": self.limit}
        return {
            "generated": self.generated,
            "manual_seed_from": manuals[0].seed,
            "manual_config": {"min_steps": self.min_steps, "max_steps": self.max_steps},
        }

    @classmethod
    def from_record(cls, record: object) -> ManualSource:
        """The source a results.json ``config.source`` records (a record without a step range
        is the generator's default); a one-line BenchError when it is neither kind."""
        try:
            if isinstance(record, dict) and "generated" in record:
                steps = record.get("manual_config", {})
                return cls(
                    generated=int(record["generated"]),
                    min_steps=steps.get("min_steps"),
                    max_steps=steps.get("max_steps"),
                )
            if isinstance(record, dict) and "data" in record:
                limit = record.get("limit")
                return cls(
                    data=str(record["data"]),
                    split=str(record["split"]),
                    limit=None if limit is None else int(limit),
                )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise BenchError(f"{RESULTS} config.source {record!r}: unreadable ({exc})") from None
        raise BenchError(f"{RESULTS} config.source {record!r}: neither generated nor data")


def run_manuals(config: dict, workers: int = 1) -> list[Manual]:
    """The manuals a run was made on, rebuilt from its results.json ``config`` (on
    ``workers`` processes)."""
    source = ManualSource.from_record(config.get("source", {}))
    return source.manuals(track_of(config), int(config["seed"]), workers)


@dataclass
class Run:
    """One run folder as the report reads it (``index``: its steps' index, once drawn)."""

    folder: Path
    label: str
    results: dict
    per_part: pd.DataFrame
    per_manual: pd.DataFrame
    index: dict

    @property
    def config(self) -> dict:
        return self.results["config"]


def read_results(path: Path) -> dict:
    """A results.json; a one-line BenchError if it is missing, unreadable or not one."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise BenchError(f"{path}: file not found (not a legoeca-bench run folder?)") from None
    except (OSError, ValueError) as exc:
        raise BenchError(f"{path}: unreadable ({exc})") from None
    if not isinstance(data, dict) or not {"metrics", "config"} <= set(data):
        raise BenchError(f"{path}: not a legoeca-bench {RESULTS} (no metrics/config)")
    return data


def run_names(folder: Path) -> tuple[str, str]:
    """The corrector and the track named in the folder's results.json, else a generic label
    and the default track (a run from before tracks was on ``eca``): what ``score`` prints for
    a per_part.csv, wherever it is."""
    try:
        cfg = json.loads((Path(folder) / RESULTS).read_text())["config"]
        return str(cfg["corrector"]), str(cfg.get("track", DEFAULT_TRACK))
    except (OSError, ValueError, KeyError, TypeError):
        return "corrector", DEFAULT_TRACK


def load_run(folder: Path | str) -> Run:
    """Read a run folder's results.json, per_part.csv and per_manual.csv (no pictures yet)."""
    folder = Path(folder)
    results = read_results(folder / RESULTS)
    df = read_per_part(folder / PER_PART)
    try:
        per_manual = pd.read_csv(folder / PER_MANUAL, dtype={"manual": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise BenchError(f"{folder / PER_MANUAL}: unreadable ({exc})") from None
    label = f"{results['config'].get('corrector', 'corrector')} ({folder.resolve().name})"
    return Run(folder, label, results, df, per_manual, {})


def load_runs(folders: list[Path]) -> list[Run]:
    """Read run folders to be shown together: labels made unique, and refused (before anything
    is drawn) unless they can be compared (:func:`check_comparable`)."""
    if not folders:
        raise BenchError("report needs at least one run folder")
    runs = [load_run(f) for f in folders]
    labels = [r.label for r in runs]
    for i, run in enumerate(runs):
        if labels.count(run.label) > 1:
            run.label = f"{run.label} #{i + 1}"
    check_comparable(runs)
    return runs


def check_comparable(runs: list[Run]) -> None:
    """BenchError, one line naming the first difference, unless every run was made on the same
    manuals (source and the manual/step/part rows of per_part.csv), seed and track."""
    first = runs[0]

    def differ(what: str, a: object, b: object, run: Run) -> BenchError:
        return BenchError(
            f"runs differ in {what}: {first.folder} has {a!r}, {run.folder} has {b!r}; "
            "only runs on the same manuals, seed and track are compared"
        )

    keys = ["manual", "step", "part", "part_id"]
    rows0 = first.per_part[keys].sort_values(keys).to_numpy().tolist()
    for run in runs[1:]:
        a, b = first.config.get("source"), run.config.get("source")
        if a != b:
            raise differ("manuals (config.source)", a, b, run)
        m0, m1 = sorted(set(first.per_part["manual"])), sorted(set(run.per_part["manual"]))
        if m0 != m1:
            raise differ(f"manuals ({PER_PART})", _short(m0), _short(m1), run)
        for key in ("seed", *TRACK_KEYS):
            a, b = setting(first.config, key), setting(run.config, key)
            if a != b:
                raise differ(key, a, b, run)
        if first.results.get("metrics_version") != run.results.get("metrics_version"):
            a, b = first.results.get("metrics_version"), run.results.get("metrics_version")
            raise differ("metrics_version", a, b, run)
        if run.per_part[keys].sort_values(keys).to_numpy().tolist() != rows0:
            raise differ(f"steps or parts ({PER_PART})", len(rows0), len(run.per_part), run)


def setting(config: dict, key: str):
    """A run's setting ``key`` (a run from before tracks was on the default track)."""
    return config.get(key, DEFAULT_TRACK if key == "track" else None)


def _short(items: list[str]) -> str:
    return ", ".join(items[:3]) + (f", … ({len(items)})" if len(items) > 3 else "")

"""Scoring core of legoeca-bench: each metric exactly as the SCANet paper defines it.

Every function is pure: it reads plain arrays or a per-part table and returns a number or a
table. The per-part table has one row per part per step (the parts *added* in that step, i.e.
the parts the corrector is asked about), with at least these columns:

- ``manual``, ``step``, ``part``: the row's identity; a *step* is a unique ``(manual, step)``.
- ``asm_correct``, ``cor_correct``: 0/1, is the assembler's pose / the corrected pose right
  (exact lattice position of the keypoint and a yaw equivalent under the part's symmetry; that
  judgement is made upstream, these functions only count).
- ``asm_status``: the true status of the assembler's pose, one of :data:`STATUSES`.
- ``pred_status``: the status the corrector predicted for that pose, one of :data:`STATUSES`.

Choices common to all functions:

- Fractions are returned in [0, 1] (the paper prints percentages).
- A metric whose denominator is empty raises ``ValueError`` (accuracy, MTC: there is nothing to
  score) or returns ``None`` (CR, MPR: "no originally wrong parts" is a legitimate outcome).
- Bumping :data:`METRICS_VERSION` is required whenever any definition below changes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.chains import CORRECTED, POSE_AXES, SHOWN
from benchmark.errors import BenchError
from legoeca.assembly import STATUSES

METRICS_VERSION = "1"

STEP_KEYS: tuple[str, str] = ("manual", "step")

_GT_COLUMNS = tuple(f"gt_{a}" for a in POSE_AXES)
_POSE_COLUMNS = [*_GT_COLUMNS, *SHOWN.pose_columns, *CORRECTED.pose_columns]
_STATUS_COLUMNS = (SHOWN.status_column, "pred_status")
_CORRECT_COLUMNS = (SHOWN.correct_column, CORRECTED.correct_column)
#: The columns every per_part.csv has, first and in this order (the chains' from benchmark.chains).
PER_PART_COLUMNS: list[str] = [
    *STEP_KEYS,
    "part",
    "part_id",
    *_POSE_COLUMNS,
    *_STATUS_COLUMNS,
    *_CORRECT_COLUMNS,
]


# --------------------------------------------------------------------------- helpers


def _require(df: pd.DataFrame, columns: tuple[str, ...] | list[str]) -> None:
    """Raise ValueError naming the first column of ``columns`` missing from ``df``."""
    for col in columns:
        if col not in df.columns:
            raise ValueError(f"per-part table has no column {col!r}")


def _binary(values: pd.Series, name: str) -> np.ndarray:
    """Return ``values`` as a bool array, refusing anything that is not 0/1 (or bool)."""
    arr = np.asarray(values)
    if arr.dtype == bool:
        return arr
    try:
        num = arr.astype(float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must hold 0/1 values") from exc
    if not np.isin(num, (0.0, 1.0)).all():
        bad = num[~np.isin(num, (0.0, 1.0))][0]
        raise ValueError(f"{name} must hold 0/1 values, found {bad!r}")
    return num == 1.0


def _step_all_correct(df: pd.DataFrame, col: str) -> pd.Series:
    """Per (manual, step): True when every part of the step is correct under ``col``."""
    _require(df, [*STEP_KEYS, col])
    if df.empty:
        raise ValueError("per-part table is empty: there are no steps to score")
    ok = pd.Series(_binary(df[col], col), index=df.index)
    return ok.groupby([df["manual"], df["step"]], sort=True).all()


# --------------------------------------------------------------------------- metrics


def component_accuracy(correct: pd.Series) -> float:
    """Component pose accuracy: correct parts / all parts, micro-averaged over the test set.

    Definition (paper, Sec. "Evaluation Metrics", after MEPNet): the fraction of component
    (part) poses that are right. Choices: every part of every step of every manual counts once
    (micro-average; manuals with more parts weigh more); ``correct`` is a 0/1 or bool Series,
    one entry per part; an empty Series raises ``ValueError``.
    """
    ok = _binary(correct, getattr(correct, "name", None) or "correct")
    if ok.size == 0:
        raise ValueError("component_accuracy of zero parts is undefined")
    return float(ok.mean())


def step_accuracy(df: pd.DataFrame, col: str) -> float:
    """Step-wise pose accuracy: steps whose parts are all correct / all steps.

    Definition (paper): "considering a step correct if all component predictions in that step
    are correct". Choices: a step is a unique ``(manual, step)`` pair present in ``df`` (steps
    without rows are not seen and do not count); the ratio is pooled over all steps of all
    manuals (micro-average); ``col`` is ``asm_correct`` or ``cor_correct``.
    """
    return float(_step_all_correct(df, col).mean())


def mtc(df: pd.DataFrame, col: str) -> float:
    """Normalised Mistakes To Complete: per manual, steps with any wrong part / steps; mean.

    Definition (paper, after Chen et al., ICCV 2019, in the setwise setting of MEPNet): the
    number of steps that needed a fix to complete the manual, normalised by its step count.
    Choices: a step counts as a mistake when at least one of its parts is wrong under ``col``
    (so per manual MTC = 1 - that manual's step accuracy); the per-manual ratios are then
    averaged with equal weight per manual (macro-average), which is why MTC is in general
    *not* 1 - :func:`step_accuracy` (that one is pooled over steps). Lower is better.
    """
    all_ok = _step_all_correct(df, col)
    per_manual = (~all_ok).groupby(level="manual", sort=True).mean()
    return float(per_manual.mean())


def correction_rate(df: pd.DataFrame) -> float | None:
    """Correction Rate CR = N_c / N_ic: originally wrong parts made right / originally wrong.

    Definition (paper, Eq. CR): N_c is the number of originally incorrect components corrected
    to the correct pose, N_ic the number of originally incorrect components. Choices:
    "originally incorrect" means ``asm_correct == 0``; "corrected to the correct pose" means
    ``cor_correct == 1`` on those rows; returns ``None`` when no part was originally wrong.
    Higher is better.
    """
    _require(df, _CORRECT_COLUMNS)
    asm = _binary(df["asm_correct"], "asm_correct")
    cor = _binary(df["cor_correct"], "cor_correct")
    n_wrong = int((~asm).sum())
    if n_wrong == 0:
        return None
    return float((~asm & cor).sum() / n_wrong)


def misplacement_rate(df: pd.DataFrame) -> float | None:
    """Misplacement Rate MPR = N_w / N_c: originally right parts made wrong / originally right.

    Definition (paper, Eq. MPR): N_w is the number of originally correct components corrected
    to a wrong pose, N_c the number of originally correct components. Choices: "originally
    correct" means ``asm_correct == 1``; "corrected to a wrong pose" means ``cor_correct == 0``
    on those rows; returns ``None`` when no part was originally correct. Lower is better.
    """
    _require(df, _CORRECT_COLUMNS)
    asm = _binary(df["asm_correct"], "asm_correct")
    cor = _binary(df["cor_correct"], "cor_correct")
    n_right = int(asm.sum())
    if n_right == 0:
        return None
    return float((asm & ~cor).sum() / n_right)


def confusion(df: pd.DataFrame) -> pd.DataFrame:
    """Status confusion matrix (paper, figure 8): counts of true status x predicted status.

    Choices: rows are the true status of the assembler's pose (``asm_status``), columns the
    corrector's predicted status (``pred_status``), both in :data:`STATUSES` order and always
    all four (absent classes give zero rows/columns); every part row counts once; a status
    outside :data:`STATUSES` raises ``ValueError``. Index is named ``true``, columns
    ``predicted``.
    """
    _require(df, _STATUS_COLUMNS)
    for col in _STATUS_COLUMNS:
        bad = ~df[col].isin(STATUSES)
        if bad.any():
            raise ValueError(f"{col} has value {df[col][bad].iloc[0]!r}, not one of {STATUSES}")
    index = {s: i for i, s in enumerate(STATUSES)}
    counts = np.zeros((len(STATUSES), len(STATUSES)), dtype=np.int64)
    rows = df["asm_status"].map(index).to_numpy(dtype=np.int64)
    cols = df["pred_status"].map(index).to_numpy(dtype=np.int64)
    np.add.at(counts, (rows, cols), 1)
    return pd.DataFrame(
        counts,
        index=pd.Index(STATUSES, name="true"),
        columns=pd.Index(STATUSES, name="predicted"),
    )


def score(df: pd.DataFrame, cd: dict | None = None, columns: dict | None = None) -> dict:
    """All Table 1 metrics for the assembler alone and after correction.

    Returns ``{"assembler": M, "corrected": M}`` with M = ``{"component_acc", "step_acc",
    "mtc", "cr", "mpr", "cd"}``. Choices: each row scores its column of ``columns`` (default:
    the assembler row ``asm_correct``, the corrected row ``cor_correct``); CR and MPR always
    compare ``cor_correct`` with ``asm_correct`` (the poses the corrector was shown), so they
    are ``None`` for the assembler row (the paper prints "--"); ``cd`` comes from the optional
    ``cd`` dict ``{"assembler": float, "corrected": float}`` because the Chamfer distance needs
    the 3-D shapes and is computed elsewhere, else ``None``.
    """
    columns = columns or {"assembler": "asm_correct", "corrected": "cor_correct"}
    rows = {}
    for key in ("assembler", "corrected"):
        col = columns[key]
        _require(df, [col])
        cd_value = None if cd is None else cd.get(key)
        rows[key] = {
            "component_acc": component_accuracy(df[col]),
            "step_acc": step_accuracy(df, col),
            "mtc": mtc(df, col),
            "cr": None,
            "mpr": None,
            "cd": None if cd_value is None else float(cd_value),
        }
    rows["corrected"]["cr"] = correction_rate(df)
    rows["corrected"]["mpr"] = misplacement_rate(df)
    return rows


def score_setwise(df: pd.DataFrame, cd: dict | None = None) -> dict:
    """Table 1 rows of a setwise benchmark run: :func:`score` with each row scored by the
    chain :mod:`benchmark.chains` declares for it (the assembler row: the assembler-alone
    chain ``alone_correct``, the paper's "MEPNet" row, when the table has it).

    In the setwise protocol the assembler's poses inside the corrected chain (``asm_correct``,
    what the corrector was shown; CR and MPR compare against them) differ from a chain where
    nobody corrects. Without an ``alone_correct`` column this is :func:`score`.
    """
    from benchmark.chains import row_columns

    return score(df, cd, row_columns(df.columns))


def invalid_corrected_share(df: pd.DataFrame) -> float | None:
    """Share of corrected poses that are not valid placements on the predicted shape they were
    added to (``cor_valid == 0``); ``None`` for a table without that column or without rows."""
    if "cor_valid" not in df.columns or df.empty:
        return None
    return float(1.0 - _binary(df["cor_valid"], "cor_valid").mean())


# --------------------------------------------------------------------------- per_part.csv


def read_per_part(path: str | Path) -> pd.DataFrame:
    """Read and validate a per_part.csv, so that a malformed file fails loudly and by name.

    Checks: the file is readable CSV with a header; every column of :data:`PER_PART_COLUMNS`
    is present (extra columns are kept); at least one row; ``manual`` and ``part_id`` are read
    as strings (ids such as ``0042`` or ``3070b`` survive), ``step`` and ``part`` as integers,
    pose columns as floats (an empty cell, e.g. a part the assembler could not place, becomes
    NaN, and so does ``nan``; any other non-number is an error); statuses are in :data:`STATUSES`;
    ``asm_correct``/``cor_correct`` are 0/1; ``asm_correct == 1`` exactly when ``asm_status ==
    "correct"``; no ``(manual, step, part)`` repeats. Problems raise :class:`BenchError` with a
    one-line message naming the file and the column, or the row (0-based data row, with its
    1-based file line) and the value.
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype={"manual": str, "part_id": str}, keep_default_na=False)
    except FileNotFoundError as exc:
        raise BenchError(f"{path}: file not found") from exc
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BenchError(f"{path}: not a readable CSV ({first})") from exc
    for col in PER_PART_COLUMNS:
        if col not in df.columns:
            raise BenchError(f"{path}: missing column {col!r}")
    if df.empty:
        raise BenchError(f"{path}: no rows")

    def where(i: int) -> str:
        return f"row {i} (line {i + 2})"

    for col in ("step", "part"):
        num = pd.to_numeric(df[col], errors="coerce")
        bad = num.isna() | (num != np.floor(num))
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise BenchError(f"{path}: {where(i)}: {col} {df[col].iloc[i]!r} is not an integer")
        df[col] = num.astype(np.int64)
    for col in _POSE_COLUMNS:
        num = pd.to_numeric(df[col].replace("", np.nan), errors="coerce")
        bad = num.isna() & ~df[col].astype(str).str.strip().str.lower().isin(("", "nan"))
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise BenchError(f"{path}: {where(i)}: {col} {df[col].iloc[i]!r} is not a number")
        df[col] = num.astype(float)
    for col in _STATUS_COLUMNS:
        bad = ~df[col].isin(STATUSES)
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise BenchError(
                f"{path}: {where(i)}: {col} {df[col].iloc[i]!r} is not one of "
                + ", ".join(STATUSES)
            )
    for col in _CORRECT_COLUMNS:
        num = pd.to_numeric(df[col], errors="coerce")
        bad = ~num.isin((0, 1))
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise BenchError(f"{path}: {where(i)}: {col} {df[col].iloc[i]!r} is not 0 or 1")
        df[col] = num.astype(np.int64)
    mismatch = (df["asm_correct"] == 1) != (df["asm_status"] == "correct")
    if mismatch.any():
        i = int(np.flatnonzero(mismatch.to_numpy())[0])
        raise BenchError(
            f"{path}: {where(i)}: asm_correct {df['asm_correct'].iloc[i]} contradicts "
            f"asm_status {df['asm_status'].iloc[i]!r}"
        )
    dup = df.duplicated(subset=["manual", "step", "part"])
    if dup.any():
        i = int(np.flatnonzero(dup.to_numpy())[0])
        key = (df["manual"].iloc[i], int(df["step"].iloc[i]), int(df["part"].iloc[i]))
        raise BenchError(f"{path}: {where(i)}: (manual, step, part) {key!r} appears twice")
    return df

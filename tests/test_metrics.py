"""Metric functions on small hand-made tables with hand-computed answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.errors import BenchError
from benchmark.metrics import (
    PER_PART_COLUMNS,
    STATUSES,
    component_accuracy,
    confusion,
    correction_rate,
    misplacement_rate,
    mtc,
    read_per_part,
    score,
    step_accuracy,
)

# manual, step, part, asm_correct, cor_correct, asm_status, pred_status
ROWS = [
    ("A", 1, 0, 1, 1, "correct", "correct"),
    ("A", 1, 1, 1, 1, "correct", "correct"),
    ("A", 2, 0, 1, 1, "correct", "correct"),
    ("A", 2, 1, 0, 1, "position", "position"),  # fixed
    ("A", 3, 0, 1, 1, "correct", "position"),  # false alarm, but the fix lands right
    ("A", 4, 0, 1, 1, "correct", "correct"),
    ("A", 4, 1, 1, 1, "correct", "correct"),
    ("A", 4, 2, 1, 0, "correct", "rotation"),  # broken
    ("B", 1, 0, 0, 1, "rotation", "rotation"),  # fixed
    ("B", 1, 1, 0, 0, "both", "position"),  # still wrong
]


def table(rows: list[tuple] = ROWS) -> pd.DataFrame:
    cols = ["manual", "step", "part", "asm_correct", "cor_correct", "asm_status", "pred_status"]
    return pd.DataFrame(rows, columns=cols)


def test_component_accuracy_is_micro_average() -> None:
    df = table()
    assert component_accuracy(df["asm_correct"]) == pytest.approx(7 / 10)
    assert component_accuracy(df["cor_correct"]) == pytest.approx(8 / 10)
    assert component_accuracy(pd.Series([True, False, False, False])) == pytest.approx(0.25)


def test_component_accuracy_rejects_empty_and_non_binary() -> None:
    with pytest.raises(ValueError):
        component_accuracy(pd.Series([], dtype=int))
    with pytest.raises(ValueError, match="0/1"):
        component_accuracy(pd.Series([0, 2]))


def test_step_accuracy_counts_steps_per_manual() -> None:
    df = table()
    # Steps: A1 ok, A2 wrong, A3 ok, A4 ok, B1 wrong (A1 and B1 are different steps).
    assert step_accuracy(df, "asm_correct") == pytest.approx(3 / 5)
    # After correction: A1, A2, A3 ok; A4 and B1 wrong.
    assert step_accuracy(df, "cor_correct") == pytest.approx(3 / 5)


def test_mtc_is_mean_over_manuals_not_pooled() -> None:
    df = table()
    # A: 1 wrong step of 4; B: 1 of 1 -> (0.25 + 1) / 2 = 0.625, pooled would be 2/5 = 0.4.
    assert mtc(df, "asm_correct") == pytest.approx(0.625)
    assert mtc(df, "asm_correct") != pytest.approx(1 - step_accuracy(df, "asm_correct"))
    # Corrected: A has 1 wrong step (A4) of 4, B still 1 of 1.
    assert mtc(df, "cor_correct") == pytest.approx(0.625)


def test_mtc_all_correct_is_zero() -> None:
    df = table()
    df["asm_correct"] = 1
    assert mtc(df, "asm_correct") == 0.0
    assert step_accuracy(df, "asm_correct") == 1.0


def test_correction_and_misplacement_rates() -> None:
    df = table()
    assert correction_rate(df) == pytest.approx(2 / 3)  # 3 originally wrong, 2 fixed
    assert misplacement_rate(df) == pytest.approx(1 / 7)  # 7 originally right, 1 broken


def test_rates_none_without_denominator() -> None:
    df = table()
    all_right = df.assign(asm_correct=1)
    assert correction_rate(all_right) is None
    all_wrong = df.assign(asm_correct=0)
    assert misplacement_rate(all_wrong) is None


def test_corrector_breaking_every_correct_part_has_mpr_one() -> None:
    df = table()
    df["cor_correct"] = 0
    assert misplacement_rate(df) == 1.0
    assert correction_rate(df) == 0.0


def test_identity_correction() -> None:
    df = table()
    df["cor_correct"] = df["asm_correct"]
    m = score(df)
    assert m["corrected"]["cr"] == 0.0
    assert m["corrected"]["mpr"] == 0.0
    for key in ("component_acc", "step_acc", "mtc"):
        assert m["corrected"][key] == m["assembler"][key]


def test_score_structure_and_values() -> None:
    m = score(table(), cd={"assembler": 28.98, "corrected": 12.61})
    assert set(m) == {"assembler", "corrected"}
    keys = {"component_acc", "step_acc", "mtc", "cr", "mpr", "cd"}
    assert set(m["assembler"]) == keys and set(m["corrected"]) == keys
    assert m["assembler"]["cr"] is None and m["assembler"]["mpr"] is None
    assert m["assembler"]["component_acc"] == pytest.approx(0.7)
    assert m["corrected"]["component_acc"] == pytest.approx(0.8)
    assert m["corrected"]["cr"] == pytest.approx(2 / 3)
    assert m["assembler"]["cd"] == 28.98 and m["corrected"]["cd"] == 12.61
    assert score(table())["corrected"]["cd"] is None


def test_confusion_counts() -> None:
    conf = confusion(table())
    assert list(conf.index) == list(STATUSES) and list(conf.columns) == list(STATUSES)
    expected = [
        [5, 1, 1, 0],  # true correct (7)
        [0, 1, 0, 0],  # true position
        [0, 0, 1, 0],  # true rotation
        [0, 1, 0, 0],  # true both
    ]
    assert conf.to_numpy().tolist() == expected
    assert int(conf.to_numpy().sum()) == len(ROWS)


def test_confusion_rejects_unknown_status() -> None:
    df = table()
    df.loc[0, "pred_status"] = "wrong"
    with pytest.raises(ValueError, match="wrong"):
        confusion(df)


# --------------------------------------------------------------------------- per_part.csv


def per_part_frame() -> pd.DataFrame:
    df = table()
    n = len(df)
    df["part_id"] = ["3005", "3070b"] * (n // 2)
    for who in ("gt", "asm", "cor"):
        for axis in ("x", "y", "z", "yaw"):
            df[f"{who}_{axis}"] = np.arange(n, dtype=float)
    return df[PER_PART_COLUMNS]


def write(tmp_path: Path, df: pd.DataFrame) -> Path:
    path = tmp_path / "per_part.csv"
    df.to_csv(path, index=False)
    return path


def test_read_per_part_round_trip(tmp_path: Path) -> None:
    df = per_part_frame()
    df["manual"] = ["0042"] * 8 + ["0007"] * 2
    got = read_per_part(write(tmp_path, df))
    assert list(got.columns) == PER_PART_COLUMNS
    assert got["manual"].tolist()[0] == "0042"  # leading zeros kept
    assert got["part_id"].tolist()[:2] == ["3005", "3070b"]
    assert got["step"].dtype == np.int64 and got["asm_correct"].dtype == np.int64
    assert score(got)["corrected"]["cr"] == pytest.approx(2 / 3)


def test_read_per_part_missing_column_names_file_and_column(tmp_path: Path) -> None:
    for column in PER_PART_COLUMNS:  # each one is needed
        path = write(tmp_path, per_part_frame().drop(columns=[column]))
        with pytest.raises(BenchError) as info:
            read_per_part(path)
        assert str(info.value) == f"{path}: missing column {column!r}"


def test_read_per_part_bad_status_names_row_and_value(tmp_path: Path) -> None:
    df = per_part_frame()
    df.loc[3, "pred_status"] = "sideways"
    with pytest.raises(BenchError) as info:
        read_per_part(write(tmp_path, df))
    msg = str(info.value)
    assert "per_part.csv" in msg and "row 3" in msg and "sideways" in msg
    assert "pred_status" in msg and "\n" not in msg


def test_read_per_part_other_errors(tmp_path: Path) -> None:
    with pytest.raises(BenchError, match="not found"):
        read_per_part(tmp_path / "absent.csv")
    df = per_part_frame()
    df.loc[2, "asm_correct"] = 0  # its asm_status says correct
    with pytest.raises(BenchError, match="contradicts"):
        read_per_part(write(tmp_path, df))
    df = per_part_frame()
    df.loc[1, "cor_correct"] = 7
    with pytest.raises(BenchError, match="row 1"):
        read_per_part(write(tmp_path, df))
    df = pd.concat([per_part_frame(), per_part_frame().iloc[:1]])
    with pytest.raises(BenchError, match="twice"):
        read_per_part(write(tmp_path, df))
    df = per_part_frame().astype({"asm_x": object})
    df.loc[4, "asm_x"] = "left"
    with pytest.raises(BenchError, match="row 4 .*asm_x 'left'"):
        read_per_part(write(tmp_path, df))
    df.loc[4, "asm_x"] = ""  # a part the assembler could not place
    assert np.isnan(read_per_part(write(tmp_path, df))["asm_x"].iloc[4])
    with pytest.raises(BenchError, match="no rows"):
        read_per_part(write(tmp_path, per_part_frame().iloc[:0]))

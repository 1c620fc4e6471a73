"""The chains of poses the setwise protocol records and scores, declared once
(docs/reference/protocol.md).

A chain is one sequence of poses per part per step: which history (predicted shape) it is
added to, its per_part.csv column prefix and the Table 1 row it scores. The loop
(:mod:`benchmark.setwise`) keeps one history per distinct ``history``, and per_part.csv and
the metrics read their columns from here.

- ``shown``: the assembler's poses on the corrected history, i.e. what the corrector was
  shown (``asm_*``); CR and MPR compare the corrected chain against it.
- ``corrected``: the corrector's poses, added to the corrected history (``cor_*``); it also
  records whether each pose was a valid placement on that history (``cor_valid``).
- ``alone``: the assembler's poses on its own history, nobody correcting (``alone_*``): the
  paper's "MEPNet" row.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

POSE_AXES = ("x", "y", "z", "yaw")


@dataclass(frozen=True)
class Chain:
    """One chain: name, the history it walks, column prefix, Table 1 row."""

    name: str
    history: str  # "corrected" or "alone": the predicted shape its poses are added to
    prefix: str  # per_part.csv columns {prefix}_x/y/z/yaw, {prefix}_status, {prefix}_correct
    row: str | None  # the Table 1 row it scores, if any
    records_validity: bool = False  # also {prefix}_valid: a valid placement on its history

    @property
    def pose_columns(self) -> tuple[str, ...]:
        """{prefix}_x, _y, _z, _yaw."""
        return tuple(f"{self.prefix}_{a}" for a in POSE_AXES)

    @property
    def status_column(self) -> str:
        return f"{self.prefix}_status"

    @property
    def columns(self) -> tuple[str, ...]:
        """This chain's per_part.csv columns, in file order."""
        cols = [*self.pose_columns, self.status_column, self.correct_column]
        if self.records_validity:
            cols.append(f"{self.prefix}_valid")
        return tuple(cols)

    @property
    def correct_column(self) -> str:
        return f"{self.prefix}_correct"


SHOWN = Chain("shown", history="corrected", prefix="asm", row=None)
CORRECTED = Chain(
    "corrected", history="corrected", prefix="cor", row="corrected", records_validity=True
)
ALONE = Chain("alone", history="alone", prefix="alone", row="assembler")

#: Every chain, in the order their columns appear in per_part.csv.
CHAINS: tuple[Chain, ...] = (SHOWN, CORRECTED, ALONE)

#: Table 1 rows in print order.
ROWS: tuple[str, ...] = ("assembler", "corrected")


def row_columns(columns: Iterable[str]) -> dict[str, str]:
    """For each Table 1 row, the ``*_correct`` column that scores it in a table with these
    columns: the declared chain's, or the shown chain's for the assembler row of a table
    without an alone chain (a plain two-column table)."""
    have = set(columns)
    out = {}
    for row in ROWS:
        chain = next(c for c in CHAINS if c.row == row)
        col = chain.correct_column
        out[row] = col if col in have or row != "assembler" else SHOWN.correct_column
    return out

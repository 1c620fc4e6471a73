"""A corrector's answer: its one plain format and its one check
(docs/reference/writing-a-corrector.md, "Answers").

An answer is one ``(status, Pose)`` per part of the step, in the order of ``view.parts``: a
status in :data:`legoeca.assembly.STATUSES` and a Pose on the lattice (x and z multiples of
0.5 stud, y whole plates, yaw an int 0-3) whose part stays inside the 130³ grid.

Every answer is first put in one plain format by :func:`to_plain`, a :class:`PlainAnswer`
of strings, numbers, tuples, lists and dicts only: a list of ``(status, (x, y, z, yaw))`` with
each Pose as its four fields, as they are; whatever is not of the expected kind becomes
``{"odd": repr}``, so the check can name it. The sandboxed corrector makes it in its own
process and sends it over its pipe (:mod:`benchmark.wire`); an in-process one is converted
here. :func:`check_answer` then checks the plain form, once, for
both, and refuses anything else with a one-line :class:`BenchError` naming the corrector and
the field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.errors import BenchError
from legoeca.assembly import GRID_SHAPE, STATUSES, Assembly, Pose
from legoeca.step import lattice_problem

_PLAIN_NUMBERS = (int, float, bool)


class _Shown(str):
    """Text that a message shows as it is (the repr of an odd value, taken where it was)."""

    def __repr__(self) -> str:
        return str(self)


def _odd(value: Any) -> dict[str, str]:
    return {"odd": repr(value)[:200]}


def _is_odd(value: Any) -> bool:
    return type(value) is dict and set(value) == {"odd"} and type(value["odd"]) is str


@dataclass(frozen=True)
class PlainAnswer:
    """An answer in the plain format: its decisions, or ``None`` and what it was instead."""

    decisions: list | None
    odd: str = ""

    def to_wire(self) -> tuple:
        return (self.decisions, self.odd)

    @classmethod
    def from_wire(cls, data: Any) -> PlainAnswer:
        """What the sandbox's child sent (any plain data; the check refuses what is wrong)."""
        if type(data) is tuple and len(data) == 2 and type(data[1]) is str:
            if data[0] is None or type(data[0]) is list:
                return cls(*data)
        return cls(None, "a malformed answer")


def to_plain(answer: Any) -> PlainAnswer:
    """An answer in the plain format (see the module docstring); never raises."""
    if isinstance(answer, PlainAnswer):
        return answer
    try:
        items = list(answer)
    except Exception:
        return PlainAnswer(None, type(answer).__name__)
    out: list[Any] = []
    for item in items:
        if not isinstance(item, tuple | list) or len(item) != 2:
            out.append(_odd(item))
            continue
        status, pose = item
        status = status if type(status) is str else _odd(status)
        if type(pose) is Pose:
            fields = (pose.x, pose.y, pose.z, pose.yaw)
            pose = tuple(v if type(v) in _PLAIN_NUMBERS else _odd(v) for v in fields)
        elif pose is not None:
            pose = _odd(pose)
        out.append((status, pose))
    return PlainAnswer(out)


def check_answer(
    answer: Any, shape: Assembly, parts: tuple, who: str
) -> tuple[tuple[str, ...], tuple[Pose, ...]]:
    """The statuses and poses of a valid answer (any form: it is made plain first) for
    ``parts`` (``listed_parts`` of the step) on the harness's own predicted ``shape``;
    BenchError naming ``who`` and the field."""
    name = f"corrector {who!r}"
    plain = to_plain(answer)
    decisions = plain.decisions
    if decisions is None:
        raise BenchError(f"{name} returned {plain.odd}, not a list of (status, pose) decisions")
    if len(decisions) != len(parts):
        raise BenchError(
            f"{name} returned {len(decisions)} decisions for {len(parts)} parts "
            "(one per part, in the order of view.parts)"
        )
    statuses, poses = [], []
    for i, (decision, part) in enumerate(zip(decisions, parts, strict=True)):
        where = f"{name}: decision {i} ({part.part_id})"
        if not isinstance(decision, tuple | list) or len(decision) != 2:
            raise BenchError(f"{where}: {_shown(decision)!r} is not a (status, pose) pair")
        status, fields = decision
        if type(status) is not str or status not in STATUSES:
            raise BenchError(
                f"{where}: status {_shown(status)!r} is not one of {', '.join(STATUSES)}"
            )
        if not (type(fields) is tuple and len(fields) == 4):
            raise BenchError(f"{where}: pose: {_shown(fields)!r} is not a Pose")
        problem = lattice_problem(*(_shown(v) for v in fields))
        if problem:
            raise BenchError(f"{where}: pose: {problem}")
        pose = Pose(*fields)
        vox = shape.part_voxels(shape.catalog[part.part_id], pose)
        if np.any(vox < 0) or np.any(vox >= np.asarray(GRID_SHAPE)):
            raise BenchError(f"{where}: pose {pose}: the part would leave the 130³ grid")
        statuses.append(status)
        poses.append(pose)
    return tuple(statuses), tuple(poses)


def _shown(value: Any) -> Any:
    """An odd value as the text it was shown by, anything else as it is."""
    return _Shown(value["odd"]) if _is_odd(value) else value

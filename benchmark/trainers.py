"""Trainers are plug-ins too: ``legoeca-bench train MODEL [STEP]`` resolves MODEL with the one
loader (:mod:`legoeca.plugins`: ``module:attr``, or an entry point in the group
``legoeca.trainers``, as every model's is; none is built in) and runs one of its declared steps
(docs/reference/writing-a-corrector.md, "Trainers").

A trainer is a :class:`Trainer` (or a class or function that makes one with no arguments):
its name and its steps, each a :class:`TrainStep` with the options it declares. Every step
gets one :class:`TrainJob`: what the core CLI knows of any training (data, output, seed,
resume, the executor for preparation work, progress) and the step's checked options.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmark.errors import BenchError
from legoeca import plugins
from legoeca.plugins import Kind, Option

__all__ = ["DEFAULT_STEP", "TrainJob", "TrainStep", "Trainer"]

#: The step ``legoeca-bench train MODEL`` runs when none is named.
DEFAULT_STEP = "train"


@dataclass(frozen=True)
class TrainJob:
    """What a trainer step is given: the dataset, where to write, the seed, whether to resume,
    the executor for preparation work (a :class:`legoeca.executors.ExecutorConfig`), progress,
    the step's checked options, and a function for log lines (stderr)."""

    data: Path
    out: Path | None
    seed: int = 0
    resume: bool = False
    pool: Any = None
    progress: bool = True
    options: Mapping[str, Any] = field(default_factory=dict)
    say: Callable[[str], None] = print


@dataclass(frozen=True)
class TrainStep:
    """One step of a trainer: ``run(job)`` returns the text to print; ``OPTIONS`` are the
    ``-o KEY=VALUE`` options it declares."""

    run: Callable[[TrainJob], str]
    summary: str
    OPTIONS: tuple[Option, ...] = ()


@dataclass(frozen=True)
class Trainer:
    """A trainer plug-in: its name and its steps by name (``train`` is the one run by
    default; others, such as preparing inputs or tuning on val, are the trainer's own), and
    the one line ``legoeca-bench list`` shows for it."""

    name: str
    steps: Mapping[str, TrainStep]
    SUMMARY: str = ""


#: No trainer is built in: every one is an entry point (models' are) or ``module:attr``.
TRAINERS = Kind("trainer", "legoeca.trainers", "steps", {}, BenchError)


def load_trainer(spec: str) -> Trainer:
    """The trainer a spec names (made with no arguments when it is a class or a function)."""
    obj = plugins.find(TRAINERS, spec)
    if not isinstance(obj, Trainer) and callable(obj):
        try:
            obj = obj()
        except Exception as exc:
            raise BenchError(
                f"trainer {spec!r}: making it failed ({type(exc).__name__}: {exc})"
            ) from exc
    if not isinstance(obj, Trainer) or DEFAULT_STEP not in obj.steps:
        raise BenchError(f"trainer {spec!r} is not a Trainer with a {DEFAULT_STEP!r} step")
    return obj


def trainer_step(spec: str, step: str | None) -> tuple[TrainStep, str]:
    """The step ``step`` (default ``train``) of trainer ``spec``, and its label for messages."""
    trainer = load_trainer(spec)
    name = step or DEFAULT_STEP
    if name not in trainer.steps:
        raise BenchError(
            f"trainer {spec!r} has no step {name!r}; its steps: {', '.join(trainer.steps)}"
        )
    return trainer.steps[name], f"{spec} {name}"


def step_options(step: TrainStep, label: str, given: dict[str, str]) -> dict:
    """A step's ``-o`` options checked against its declaration (one line naming the option)."""
    return plugins.check_options(TRAINERS, label, step, given)


def describe() -> list[tuple[str, str]]:
    """(name, one-line summary) of every known trainer."""
    return plugins.describe(TRAINERS)

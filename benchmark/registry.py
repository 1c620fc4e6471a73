"""Find correctors and assemblers by name: built-ins, ``module:attr``, or installed plug-ins.

A corrector spec is resolved, in this order, as

1. a built-in name (``identity``, ``random``, ``oracle``, ``render-compare``, ``scanet``);
2. ``module:attr`` (``attr`` may be dotted): an importable object;
3. the name of an entry point in the group ``legoeca.correctors`` of an installed package.

The object found is either a factory, called with one :class:`CorrectorEnv` (a class whose
``__init__`` takes the env works), or a ready corrector instance (anything with ``correct``
that is not a class). Specs, not objects, travel to the parallel workers, which resolve them
again, so plug-ins need not be picklable.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from benchmark.correctors.base import OPTIONAL_INPUTS, Corrector, CorrectorEnv
from benchmark.errors import BenchError

ENTRY_POINT_GROUP = "legoeca.correctors"


@dataclass(frozen=True)
class Builtin:
    """A built-in corrector: where its class lives and one line saying what it is for."""

    target: str
    summary: str


BUILTINS: dict[str, Builtin] = {
    "identity": Builtin(
        "benchmark.correctors.identity:IdentityCorrector",
        "changes nothing, calls every part correct (its row equals the assembler's)",
    ),
    "random": Builtin(
        "benchmark.correctors.random_:RandomCorrector",
        "seeded coin per part: keeps half, moves or turns the rest (chance level)",
    ),
    "oracle": Builtin(
        "benchmark.correctors.oracle:OracleCorrector",
        "reads the ground truth and fixes every part (upper bound; marked as using GT)",
    ),
    "render-compare": Builtin(
        "benchmark.correctors.render_compare:RenderCompareCorrector",
        "training-free: renders each part and its alternatives, keeps the best image fit",
    ),
    "scanet": Builtin(
        "benchmark.scanet.corrector:ScanetCorrector",
        "the paper's learned corrector; needs --checkpoint RUN/best.pt (legoeca-bench train)",
    ),
}

ASSEMBLERS: dict[str, str] = {"default": "legoeca.assemblers.default:DefaultAssembler"}


def entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    """Installed plug-in correctors (group ``legoeca.correctors``), by name."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def known_names() -> list[str]:
    """Built-in names first, then the installed plug-ins, for messages and ``list``."""
    return list(BUILTINS) + sorted(set(entry_points()) - set(BUILTINS))


def describe() -> list[tuple[str, str]]:
    """(name, one-line summary) of every known corrector."""
    rows = [(name, b.summary) for name, b in BUILTINS.items()]
    for name, ep in sorted(entry_points().items()):
        if name not in BUILTINS:
            rows.append((name, f"plug-in {ep.value}"))
    return rows


def load_object(target: str, what: str = "corrector") -> Any:
    """Import ``module:attr`` (dotted attr allowed); a failure is a one-line BenchError."""
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise BenchError(f"{what} {target!r}: expected module:attr")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise BenchError(f"{what} {target!r}: cannot import {module_name!r} ({exc})") from exc
    for piece in attr.split("."):
        try:
            obj = getattr(obj, piece)
        except AttributeError:
            raise BenchError(f"{what} {target!r}: {module_name} has no {attr!r}") from None
    return obj


def find_corrector(spec: str) -> Any:
    """The factory or instance a spec names; unknown names list the known ones."""
    if spec in BUILTINS:
        return load_object(BUILTINS[spec].target)
    if ":" in spec:
        return load_object(spec)
    eps = entry_points()
    if spec in eps:
        try:
            return eps[spec].load()
        except Exception as exc:
            raise BenchError(f"corrector {spec!r}: its entry point failed to load ({exc})") from exc
    raise BenchError(
        f"unknown corrector {spec!r}; known: {', '.join(known_names())} (or module:attr)"
    )


def build_corrector(spec: str, env: CorrectorEnv) -> Corrector:
    """Resolve a spec and build the corrector, checking it has what the protocol needs."""
    obj = find_corrector(spec)
    corrector = obj(env) if isinstance(obj, type) or not hasattr(obj, "correct") else obj
    if not callable(getattr(corrector, "correct", None)):
        raise BenchError(f"corrector {spec!r} has no correct(view) method")
    if not isinstance(getattr(corrector, "name", None), str):
        raise BenchError(f"corrector {spec!r} has no name")
    needs = frozenset(getattr(corrector, "needs", frozenset()))
    unknown = needs - OPTIONAL_INPUTS
    if unknown:
        raise BenchError(
            f"corrector {spec!r} needs {sorted(unknown)}, not among {sorted(OPTIONAL_INPUTS)}"
        )
    return corrector


def build_assembler(spec: str, renderer: Any) -> Any:
    """The assembler a spec names (``default`` or ``module:attr``), built as
    ``factory(renderer=renderer)``."""
    target = ASSEMBLERS.get(spec, spec)
    if ":" not in target:
        raise BenchError(
            f"unknown assembler {spec!r}; known: {', '.join(ASSEMBLERS)} (or module:attr)"
        )
    factory: Callable[..., Any] = load_object(target, "assembler")
    assembler = factory(renderer=renderer)
    if not callable(getattr(assembler, "assemble", None)):
        raise BenchError(f"assembler {spec!r} has no assemble(step) method")
    return assembler

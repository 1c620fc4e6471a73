"""The built-in correctors and the listing of every known one (``legoeca-bench list``). The
built-ins are the baselines; models plug in by entry point (pyproject.toml), as a third
party's do.

Specs are resolved by :mod:`legoeca.plugins` (built-in name, ``module:attr``, entry points in
the group ``legoeca.correctors``), with the one calling convention ``factory(env)`` shared
with assemblers; :func:`open_built_corrector` builds one on a renderer of its own (in the
harness, or in the sandbox's child, :mod:`benchmark.sandbox_child`), and a run gets its
corrector from :func:`benchmark.runner.open_corrector`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from typing import Any

from benchmark.correctors.base import OPTIONAL_INPUTS, Corrector, CorrectorEnv
from benchmark.errors import BenchError
from legoeca import plugins
from legoeca.plugins import Builtin, Kind

CORRECTORS = Kind(
    "corrector",
    "legoeca.correctors",
    "correct",
    {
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
    },
    BenchError,
)

#: Assemblers the benchmark can be given: the same loader and table as ``legoeca generate``.
ASSEMBLERS = plugins.ASSEMBLERS


def describe() -> list[tuple[str, str]]:
    """(name, one-line summary) of every known corrector."""
    return plugins.describe(CORRECTORS)


def corrector_options(spec: str, given: dict[str, str]) -> dict:
    """The ``-o KEY=VALUE`` options of corrector ``spec`` checked against its declaration and
    resolved by its hook, in the harness, before the run (so results.json records them)."""
    return plugins.check_options(CORRECTORS, spec, plugins.find(CORRECTORS, spec), given)


def build_corrector(spec: Any, env: CorrectorEnv) -> Corrector:
    """Resolve a corrector spec (or take a factory or instance), build it with ``factory(env)``
    and check it has what the protocol needs (:func:`checked`)."""
    return checked(plugins.build(CORRECTORS, spec, env), spec)


def checked(corrector: Any, spec: Any) -> Corrector:
    """``corrector`` (built from ``spec``) if it has what the protocol needs: a ``name`` and
    known ``needs``; a one-line BenchError otherwise."""
    label = spec if isinstance(spec, str) else plugins.name_of(corrector)
    if not isinstance(getattr(corrector, "name", None), str):
        raise BenchError(f"corrector {label!r} has no name")
    needs = frozenset(getattr(corrector, "needs", frozenset()))
    unknown = needs - OPTIONAL_INPUTS
    if unknown:
        raise BenchError(
            f"corrector {label!r} needs {sorted(unknown)}, not among {sorted(OPTIONAL_INPUTS)}"
        )
    return corrector


@contextlib.contextmanager
def open_built_corrector(
    spec: Any,
    image_size: int,
    options: Mapping[str, Any],
    backend: str | None = None,
    renderer_factory: Any = None,
) -> Iterator[tuple[Corrector, Any]]:
    """A corrector built here on a renderer of its own (one that never drew the ground
    truth) and the catalog it was given; both closed after. The sandbox's child and the
    in-process run build it this one way: resolved and built by
    :func:`legoeca.tools.open_plugin`, then :func:`checked`."""
    from legoeca.tools import open_plugin

    with open_plugin(CORRECTORS, spec, image_size, options, backend, renderer_factory) as (
        corrector,
        env,
    ):
        yield checked(corrector, spec), env.catalog

"""The built-in correctors and the listing of every known one (``legoeca-bench list``).

Specs are resolved by :mod:`legoeca.plugins` (built-in name, ``module:attr``, entry points in
the group ``legoeca.correctors``), with the one calling convention ``factory(env)`` shared
with assemblers; a run builds its corrector in :func:`benchmark.runner.open_corrector`.
"""

from __future__ import annotations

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

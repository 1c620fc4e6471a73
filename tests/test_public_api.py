"""Models stand on the public surface (docs/reference/public-api.md), as a third party's would.

- Every module of a model package (each package that pyproject.toml registers by entry point:
  SCANet's, and any later model's) imports from ``legoeca`` and ``benchmark`` only names on the
  public surface: the modules of ``PUBLIC`` and, in each, the names of its ``__all__``.
- Every public name exists, says what it is, and the reference page lists it.
- SCANet is found through its entry points, not a built-in table.
- A model package's modules import one another without a circle.
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import importlib.util
import inspect
import tomllib
from pathlib import Path

import pytest

from benchmark.errors import BenchError
from benchmark.registry import CORRECTORS
from benchmark.trainers import TRAINERS
from legoeca import plugins

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "reference" / "public-api.md"

#: The modules a plug-in may import from; in each, the names of its ``__all__``.
PUBLIC = (
    "legoeca.errors",
    "legoeca.parts",
    "legoeca.assembly",
    "legoeca.camera",
    "legoeca.scene",
    "legoeca.plugins",
    "legoeca.assemblers",
    "legoeca.shards",
    "legoeca.shards.torch_dataset",
    "legoeca.nets",
    "legoeca.executors",
    "legoeca.configdiff",
    "legoeca.atomic",
    "benchmark.errors",
    "legoeca.tools",
    "benchmark.correctors.base",
    "benchmark.correctors.render_compare",
    "benchmark.correctors.sprites",
    "benchmark.correctors.features",
    "benchmark.replay",
    "benchmark.trainers",
)
PLUGIN_GROUPS = ("legoeca.assemblers", "legoeca.correctors", "legoeca.trainers")


def public_names() -> dict[str, set[str]]:
    return {name: set(importlib.import_module(name).__all__) for name in PUBLIC}


def declared_entry_points() -> dict[str, dict[str, str]]:
    """pyproject.toml's plug-in entry points: group → name → target."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    groups = project.get("entry-points", {})
    return {group: dict(groups.get(group, {})) for group in PLUGIN_GROUPS}


def model_packages() -> dict[str, Path]:
    """The packages that hold a registered plug-in (the package of each target's module)."""
    out = {}
    for targets in declared_entry_points().values():
        for target in targets.values():
            module = target.partition(":")[0]
            origin = Path(importlib.util.find_spec(module).origin)
            package = module if origin.name == "__init__.py" else module.rpartition(".")[0]
            out[package] = origin.parent
    return out


def _absolute(node: ast.ImportFrom, package: str) -> str:
    """The absolute module of a ``from … import`` in a module of ``package``."""
    if not node.level:
        return node.module or ""
    base = package.split(".")
    base = base[: len(base) - node.level + 1]
    return ".".join([*base, *([node.module] if node.module else [])])


def _imports(source: str, package: str):
    """(line, module, names) of every import in ``source``, functions' own included; names
    is None for ``import module``."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, _absolute(node, package), [a.name for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            yield node.lineno, node.args[0].value, None


def off_surface(
    source: str, here: str, package: str, public: dict[str, set[str]], where: str
) -> list[str]:
    """Each import in ``source`` (a module of package ``here`` inside model ``package``) of a
    ``legoeca`` or ``benchmark`` name off the public surface, as ``WHERE:LINE: what``; the
    model's own modules are its own business."""
    problems = []
    for line, module, names in _imports(source, here):
        if module.split(".")[0] not in ("legoeca", "benchmark"):
            continue
        if module == package or module.startswith(package + "."):
            continue
        if names is None:
            if module not in public:
                problems.append(f"{where}:{line}: import {module} (not a public module)")
            continue
        for name in names:
            if f"{module}.{name}" in public:  # from legoeca import plugins
                continue
            if module not in public:
                problems.append(f"{where}:{line}: from {module} import {name} (not public)")
            elif name != "*" and name not in public[module]:
                problems.append(f"{where}:{line}: {module}.{name} is not in its __all__")
    return problems


def test_models_import_only_the_public_surface():
    packages = model_packages()
    assert "benchmark.scanet" in packages  # registered, so held to the surface
    public = public_names()
    problems = []
    for package, folder in packages.items():
        for path in sorted(folder.rglob("*.py")):
            sub = ".".join(path.relative_to(folder).parent.parts)
            here = f"{package}.{sub}" if sub else package
            where = str(path.relative_to(ROOT))
            problems += off_surface(path.read_text(), here, package, public, where)
    assert not problems, "\n".join(problems)


def test_the_check_catches_what_is_off_the_surface():
    public = public_names()
    source = """
from legoeca.shards.writer import LIBVER
from legoeca.shards import append_rows, LIBVER
import legoeca.shards.handles
from ..registry import CORRECTORS
from legoeca import generate

def later():
    from legoeca.assemblers.lifting import connection_candidates
    importlib.import_module("legoeca.shards.reader")

from legoeca.shards import create_table_file
from legoeca import plugins
from benchmark.correctors.base import StepView
from .data import prepare
from benchmark.scanet.config import load_config
import numpy
"""
    problems = off_surface(source, "benchmark.scanet", "benchmark.scanet", public, "m.py")
    assert [p.split(": ", 1)[1] for p in problems] == [
        "from legoeca.shards.writer import LIBVER (not public)",
        "legoeca.shards.LIBVER is not in its __all__",
        "import legoeca.shards.handles (not a public module)",
        "from benchmark.registry import CORRECTORS (not public)",
        "from legoeca import generate (not public)",
        "from legoeca.assemblers.lifting import connection_candidates (not public)",
        "import legoeca.shards.reader (not a public module)",
    ]


def _documented(obj) -> bool:
    doc = obj.__dict__.get("__doc__") if isinstance(obj, type) else obj.__doc__
    return bool(doc) and not doc.startswith(f"{getattr(obj, '__name__', '')}(")  # dataclass's


def test_every_public_name_exists_and_says_what_it_is():
    for module, names in public_names().items():
        mod = importlib.import_module(module)
        assert mod.__doc__, module
        for name in sorted(names):
            assert not name.startswith("_"), (module, name)
            obj = getattr(mod, name)  # AttributeError: __all__ names what is not there
            if inspect.isclass(obj) or inspect.isfunction(obj):
                assert _documented(obj), f"{module}.{name} has no docstring"


def test_the_reference_page_lists_every_public_name():
    text = DOC.read_text()
    missing = [f"`{m}`" for m in PUBLIC if f"`{m}`" not in text]
    for module, names in public_names().items():
        missing += [f"{module}: `{n}`" for n in sorted(names) if f"`{n}`" not in text]
    assert not missing, f"{DOC.relative_to(ROOT)} does not list: {', '.join(missing)}"


# ---------------------------------------------------------------------- registration
def test_scanet_is_registered_by_entry_point_not_built_in():
    from benchmark.scanet.plugin import TRAINER, scanet_corrector

    declared = declared_entry_points()
    assert declared["legoeca.correctors"]["scanet"] == "benchmark.scanet.plugin:scanet_corrector"
    assert declared["legoeca.trainers"]["scanet"] == "benchmark.scanet.plugin:TRAINER"
    assert "scanet" not in CORRECTORS.builtins and "scanet" not in TRAINERS.builtins
    for kind in (CORRECTORS, TRAINERS):
        installed = {n: ep.value for n, ep in plugins.entry_points(kind).items()}
        wanted = declared[kind.group]
        assert {n: installed.get(n) for n in wanted} == wanted, (
            f"the installed entry points of {kind.group} are stale: run `make install`"
        )
    assert plugins.find(CORRECTORS, "scanet") is scanet_corrector
    assert plugins.find(TRAINERS, "scanet") is TRAINER
    rows = dict(plugins.describe(CORRECTORS))
    assert rows["scanet"] == scanet_corrector.SUMMARY  # its own line in `legoeca-bench list`
    assert dict(plugins.describe(TRAINERS))["scanet"] == TRAINER.SUMMARY


def test_without_its_entry_points_scanet_is_unknown(monkeypatch):
    """Nothing but the entry point knows SCANet: with none installed, both CLIs' lookups fail."""
    from click.testing import CliRunner

    from benchmark.cli import main

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: [])
    for kind in (CORRECTORS, TRAINERS):
        with pytest.raises(BenchError, match=f"unknown {kind.what} 'scanet'"):
            plugins.find(kind, "scanet")
    res = CliRunner().invoke(main, ["train", "scanet", "--data", ".", "--out", "x"])
    assert res.exit_code == 2 and "unknown trainer 'scanet'" in res.output, res.output
    listing = CliRunner().invoke(main, ["list"])
    assert listing.exit_code == 0 and "scanet" not in listing.output


# ---------------------------------------------------------------------- circles
def _internal_graph(package: str, folder: Path) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in sorted(folder.glob("*.py")):
        mod = package if path.stem == "__init__" else f"{package}.{path.stem}"
        deps = set()
        for _, module, names in _imports(path.read_text(), package):
            if module == package:
                deps |= {f"{package}.{n}" for n in names or ()}
            elif module.startswith(package + "."):
                deps.add(module)
        graph[mod] = deps - {mod}
    return graph


def _circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (its modules in order), or None."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return path[path.index(dep) :] + [dep]
            if dep not in state and (found := visit(dep)):
                return found
        state[node] = 2
        path.pop()
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_model_packages_have_no_import_circle():
    assert _circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _circle({"a": {"b"}, "b": set()}) is None
    for package, folder in model_packages().items():
        graph = _internal_graph(package, folder)
        assert f"{package}.corrector" in graph or package != "benchmark.scanet"
        assert _circle(graph) is None, f"{package}: {' -> '.join(_circle(graph))}"

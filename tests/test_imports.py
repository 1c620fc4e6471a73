"""The shape of the code (docs/ARCHITECTURE.md, "Rules"): no import circle among the project's
modules, and no module over 450 lines outside tests.

The import graph is read from the source with :mod:`ast`, every ``import`` counted, the lazy
ones inside functions too (a circle through a lazy import is still a circle). ``import a.b.c``
is an edge to ``a.b.c`` only, not to the packages above it (Python imports those first, but
a package's ``__init__`` is not the module that asked); ``from a.b import name`` is an edge to
the submodule ``a.b.name`` when there is one, else to the package ``a.b`` (its
``__init__``). Imports under ``if TYPE_CHECKING:`` never run and are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("legoeca", "benchmark", "perf")
MAX_LINES = 450


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the project's packages by dotted name (a package by its own name)."""
    out = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of a module, anywhere in it, except under TYPE_CHECKING."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports (rules in the module docstring)."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: set[str] = set()
        for node in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                edges.update(a.name for a in node.names if a.name in modules)
                continue
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in modules:
                    edges.add(sub)
                elif base in modules:
                    edges.add(base)
        edges.discard(name)
        graph[name] = edges
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return sorted(found)


def test_no_import_circles():
    found = circles(import_graph(project_modules()))
    assert found == [], "import circles: " + "; ".join(" <-> ".join(c) for c in found)


def test_no_module_over_450_lines():
    tops = [p for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith((".", "tests"))]
    paths = sorted(ROOT.glob("*.py")) + sorted(p for top in tops for p in top.rglob("*.py"))
    long = {
        str(path.relative_to(ROOT)): n
        for path in paths
        if (n := len(path.read_text().splitlines())) > MAX_LINES
    }
    assert long == {}, f"modules over {MAX_LINES} lines: {long}"


def test_the_graph_reader_sees_circles_and_packages(tmp_path):
    """The checks above could pass by reading nothing: here a made-up project with a lazy
    circle, a package whose submodules import each other through it, and a TYPE_CHECKING
    import."""
    pkg = tmp_path / "benchmark"
    (pkg / "sub").mkdir(parents=True)
    for package in ("legoeca", "perf"):
        (tmp_path / package).mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from benchmark import b\n")
    (pkg / "b.py").write_text("from .a import f\n")
    (pkg / "c.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from benchmark.d import x\n"
    )
    (pkg / "d.py").write_text("import benchmark.c\n")
    (pkg / "sub" / "__init__.py").write_text("from .one import x\n")
    (pkg / "sub" / "one.py").write_text("from benchmark.sub.two import y\nx = y\n")
    (pkg / "sub" / "two.py").write_text("y = 1\n")
    (pkg / "e.py").write_text("from benchmark.sub import x\n")
    modules = project_modules(tmp_path)
    graph = import_graph(modules)
    assert graph["benchmark.e"] == {"benchmark.sub"}
    assert graph["benchmark.sub"] == {"benchmark.sub.one"}
    assert graph["benchmark.sub.one"] == {"benchmark.sub.two"}
    assert circles(graph) == [["benchmark.a", "benchmark.b"]]
    (pkg / "sub" / "two.py").write_text("from benchmark.sub import x\ny = 1\n")
    assert circles(import_graph(modules)) == [
        ["benchmark.a", "benchmark.b"],
        ["benchmark.sub", "benchmark.sub.one", "benchmark.sub.two"],
    ]

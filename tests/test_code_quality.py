"""ruff, mypy and the import graph over the code base, as part of the test suite (STYLE.md
rule 14; issue 14: no import cycles in either package)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("hrcstats", "simstudy")


def _tool(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if path is None:
        pytest.skip(f"{name} is not installed (pip install -e '.[test]')")
    return path


def test_ruff():
    result = subprocess.run([_tool("ruff"), "check", "."], cwd=REPO, capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy():
    result = subprocess.run([_tool("mypy"), *PACKAGES], cwd=REPO, capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stdout + result.stderr


# ---- the import graph ---------------------------------------------------------------------

def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path = REPO) -> dict[str, dict[str, int]]:
    """``{module: {imported module of the packages: line}}`` from every ``import`` statement,
    at module level, inside functions and under ``if TYPE_CHECKING`` alike (a function-level
    import that closes a cycle only hides it)."""
    files = {_module_name(p, root): p
             for pkg in PACKAGES for p in sorted((root / pkg).rglob("*.py"))}
    graph: dict[str, dict[str, int]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: dict[str, int] = {}
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, *([node.module] if node.module else [])])
                # "from pkg import module" imports the module; "from module import name" the
                # module itself
                targets = [base, *(f"{base}.{a.name}" for a in node.names)]
            for target in targets:
                if target in files and target != name:
                    edges.setdefault(target, node.lineno)
        graph[name] = edges
    return graph


def import_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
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
            visit(v)
    return sorted(found)


def test_no_import_cycles_in_either_package():
    graph = import_graph()
    assert "simstudy.protocol" in graph and "hrcstats.study" in graph
    cycles = import_cycles(graph)
    lines = [" <-> ".join(c) + ": " + "; ".join(
        f"{a} imports {b} (line {graph[a][b]})" for a in c for b in graph[a] if b in c)
        for c in cycles]
    assert not cycles, "import cycles:\n" + "\n".join(lines)


def test_the_cycle_check_finds_function_level_and_type_checking_imports(tmp_path):
    pkg = tmp_path / "simstudy"
    pkg.mkdir()
    (tmp_path / "hrcstats").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from simstudy.b import g\n    return g\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                              "    from . import c\n")
    (pkg / "c.py").write_text("from simstudy import a\n")
    graph = import_graph(tmp_path)
    assert graph["simstudy.a"] == {"simstudy.b": 2}
    assert import_cycles(graph) == [["simstudy.a", "simstudy.b", "simstudy.c"]]

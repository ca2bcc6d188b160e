"""The boundary between the two halves (DESIGN.md): ``hrcstats`` never imports ``simstudy``, and
``simstudy`` reaches ``hrcstats`` only through its public API: the names a public module lists
in ``__all__``, never an underscore name, never the report's internals."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PUBLIC_MODULES = {
    "hrcstats", "hrcstats.errors", "hrcstats.instruments", "hrcstats.manifest",
    "hrcstats.machine", "hrcstats.measures", "hrcstats.outputs", "hrcstats.plots", "hrcstats.power",
    "hrcstats.stats", "hrcstats.study",
}
"""The modules of hrcstats's public API that simstudy may use (each documents ``__all__``)."""


def _imports(package: str) -> list[tuple[Path, int, str, tuple[str, ...]]]:
    """(file, line, module, names) of every import in a package's sources."""
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.append((path, node.lineno, node.module,
                              tuple(a.name for a in node.names)))
            elif isinstance(node, ast.Import):
                found.extend((path, node.lineno, a.name, ()) for a in node.names)
    return found


def test_hrcstats_never_imports_simstudy():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {m}" for p, line, m, _ in _imports("hrcstats")
           if m == "simstudy" or m.startswith("simstudy.")]
    assert not bad, bad


def test_simstudy_uses_only_the_public_api_of_hrcstats():
    bad = []
    for path, line, module, names in _imports("simstudy"):
        if module != "hrcstats" and not module.startswith("hrcstats."):
            continue
        where = f"{path.relative_to(ROOT)}:{line}"
        if module not in PUBLIC_MODULES:
            bad.append(f"{where} imports {module}, which is not public API")
            continue
        public = set(getattr(importlib.import_module(module), "__all__", ()))
        bad.extend(f"{where} imports {module}.{n}, which {module}.__all__ does not list"
                   for n in names if n.startswith("_") or n not in public)
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(PUBLIC_MODULES))
def test_every_public_module_declares_its_api(module):
    mod = importlib.import_module(module)
    assert mod.__all__ and all(hasattr(mod, name) for name in mod.__all__)

"""Line counts and longest functions of modules and packages.

Usage::

    python benchmarks/code_shape.py hrcstats/scoring hrcstats/sources/surveys hrcstats/report

Each argument is a ``.py`` file or a folder (every ``.py`` file below it). For each module the
script prints its line count and its longest function or method (qualified name and length in
lines, from ``ast``: from the ``def`` line, decorators included, to the last line of the body),
then a total per argument. Paths that do not exist are reported as such, so the same command can
be run before and after a module becomes a package.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def _functions(tree: ast.AST) -> list[tuple[str, int]]:
    """(qualified name, length in lines) of every function and method in ``tree``."""
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                start = min([child.lineno, *(d.lineno for d in child.decorator_list)])
                end = child.end_lineno if child.end_lineno is not None else child.lineno
                found.append((name, end - start + 1))
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(tree, "")
    return found


def shape(path: Path) -> tuple[int, str, int]:
    """Line count, longest function's name and its length for one module."""
    text = path.read_text(encoding="utf-8")
    functions = _functions(ast.parse(text, filename=str(path)))
    name, length = max(functions, key=lambda f: f[1], default=("-", 0))
    return len(text.splitlines()), name, length


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip())
        return 2
    for arg in argv:
        root = Path(arg)
        if not root.exists():
            print(f"{arg}: does not exist")
            continue
        files = [root] if root.is_file() else sorted(root.rglob("*.py"))
        total = 0
        longest = ("-", "-", 0)
        for file in files:
            lines, name, length = shape(file)
            total += lines
            print(f"{file}: {lines} lines; longest function {name} ({length} lines)")
            if length > longest[2]:
                longest = (str(file), name, length)
        if root.is_dir():
            print(
                f"{arg}/ total: {len(files)} modules, {total} lines; longest function "
                f"{longest[1]} in {longest[0]} ({longest[2]} lines)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

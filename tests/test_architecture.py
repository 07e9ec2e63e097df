"""The code's shape: small modules and functions, no import circle,
no printing in the library. Read from the source with :mod:`ast` (nothing is imported).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "pvtool"
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80
MAX_PARAMETERS = 8
#: Figure-drawing code may have longer functions (one panel after the other).
DRAWING_MODULES = {"report/figures.py"}
#: The typer commands map one command-line option to one parameter each.
CLI_MODULES = {"cli.py"}
#: Where text is written to the terminal (the CLI's progress drawing).
PRINTING_MODULES = {"progress.py"}


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _rel(path: Path) -> str:
    return path.relative_to(PACKAGE).as_posix()


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


@pytest.mark.parametrize("path", _modules(), ids=_rel)
def test_module_size(path: Path) -> None:
    n = len(path.read_text().splitlines())
    assert n <= MAX_MODULE_LINES, f"{_rel(path)}: {n} lines"


@pytest.mark.parametrize("path", _modules(), ids=_rel)
def test_function_size_and_parameters(path: Path) -> None:
    tree = ast.parse(path.read_text())
    for fn in _functions(tree):
        length = fn.end_lineno - fn.lineno + 1
        if _rel(path) not in DRAWING_MODULES:
            assert length <= MAX_FUNCTION_LINES, f"{_rel(path)}:{fn.lineno} {fn.name}: " \
                                                 f"{length} lines"
        a = fn.args
        params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
        if params and params[0].arg in ("self", "cls"):
            params = params[1:]
        if _rel(path) not in CLI_MODULES:
            assert len(params) <= MAX_PARAMETERS, f"{_rel(path)}:{fn.lineno} {fn.name}: " \
                                                  f"{len(params)} parameters"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, known: set[str]) -> set[str]:
    """pvtool modules imported anywhere in ``path`` (function-level imports included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        out |= {n for n in names if n in known}
    return out


def test_no_import_circle() -> None:
    paths = {_module_name(p): p for p in _modules()}
    known = set(paths)
    graph = {m: _imports(p, known) - {m} for m, p in paths.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("path", _modules(), ids=_rel)
def test_library_does_not_print(path: Path) -> None:
    if _rel(path) in PRINTING_MODULES:
        return
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id != "print", f"{_rel(path)}:{node.lineno}: print()"

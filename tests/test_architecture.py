"""The code's shape: small modules and functions, no import circle, a small top level of
identify/, no test or benchmark that overwrites what identification reads,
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


#: Most modules at the top of pvtool/identify/: the sub-packages carry the method.
MAX_IDENTIFY_TOP = 8


def test_identify_top_level_is_small() -> None:
    top = sorted(p.name for p in (PACKAGE / "identify").glob("*.py"))
    assert len(top) <= MAX_IDENTIFY_TOP, top


def _identify_names(tree: ast.AST) -> set[str]:
    """Names a file binds to pvtool.identify modules or their members."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                "pvtool.identify"):
            names |= {a.asname or a.name for a in node.names}
        elif isinstance(node, ast.Import):
            names |= {a.asname or a.name.split(".")[0] for a in node.names
                      if a.name.startswith("pvtool.identify")}
    return names


def _patches(path: Path) -> list[str]:
    """Where ``path`` assigns to, or monkeypatches, something of pvtool.identify."""
    tree = ast.parse(path.read_text())
    names = _identify_names(tree)
    out = []
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else []
        for t in targets:
            if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) \
                    and t.value.id in names:
                out.append(f"{path.name}:{node.lineno}: {t.value.id}.{t.attr} = ...")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in ("setattr", "setitem") and node.args:
            first = node.args[0]
            if (isinstance(first, ast.Name) and first.id in names) or (
                    isinstance(first, ast.Constant) and isinstance(first.value, str)
                    and first.value.startswith("pvtool.identify")):
                out.append(f"{path.name}:{node.lineno}: setattr of {ast.unparse(first)}")
    return out


def test_no_test_or_benchmark_patches_identification() -> None:
    """Tests and benchmarks pass :class:`~pvtool.identify.settings.IdentifySettings` (or a
    freezing rule, or a settings file) instead of overwriting what identification reads."""
    root = PACKAGE.parent
    files = sorted([*(root / "tests").rglob("*.py"), *(root / "benchmarks").glob("*.py")])
    found = [x for f in files for x in _patches(f)]
    assert not found, "\n".join(found)

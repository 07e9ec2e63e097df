"""The equation index (docs/EQUATIONS.md) against the code: every equation number cited
in pvtool/ is indexed, every indexed function exists, and one citation style is used."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
INDEX = ROOT / "docs" / "EQUATIONS.md"
#: "Eq. (3)", "Eqs. (3)-(4)", "Eqs. (19) and (22)", "Eqs. (8), (9)".
CITATION = re.compile(r"\bEqs?\. (\(\d+\)(?:(?:-|, | and )\(\d+\))*)")
#: Other ways of citing an equation that the code must not use.
OTHER_STYLES = (re.compile(r"\bEqs?\.? ?\d"), re.compile(r"\bEq\("),
                re.compile(r"\bequation \(\d+\)", re.I), re.compile(r"\(\d{1,2}\)/\(\d{1,2}\)"))


def _index() -> dict[int, list[str]]:
    rows = {}
    for line in INDEX.read_text().splitlines():
        m = re.match(r"^\| \((\d+)\) \|.*\|(.*)\|$", line)
        if m:
            rows[int(m.group(1))] = re.findall(r"`(pvtool\.[\w.]+)`", m.group(2))
    return rows


def _cited() -> dict[int, list[str]]:
    """Equation number -> files citing it (ranges expanded)."""
    out: dict[int, list[str]] = {}
    for path in sorted((ROOT / "pvtool").rglob("*.py")):
        for m in CITATION.finditer(path.read_text()):
            text = m.group(1)
            nums = [int(n) for n in re.findall(r"\((\d+)\)", text)]
            for a, b in re.findall(r"\((\d+)\)-\((\d+)\)", text):
                nums += range(int(a), int(b) + 1)
            for n in nums:
                out.setdefault(n, []).append(path.relative_to(ROOT).as_posix())
    return out


def _resolve(dotted: str):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for name in parts[i:]:
            obj = getattr(obj, name)
        return obj
    raise ModuleNotFoundError(dotted)


def test_index_is_read() -> None:
    rows = _index()
    assert set(range(2, 26)) <= set(rows), sorted(rows)
    assert all(rows.values())


def test_every_cited_equation_is_indexed() -> None:
    missing = {n: files for n, files in _cited().items() if n not in _index()}
    assert not missing, f"cited but not in {INDEX.name}: {missing}"


def test_the_code_cites_equations() -> None:
    cited = _cited()
    for n in (2, 3, 4, 16, 19, 22):
        assert n in cited, n


@pytest.mark.parametrize("eq", sorted(_index()))
def test_indexed_functions_exist(eq: int) -> None:
    for dotted in _index()[eq]:
        obj = _resolve(dotted)
        assert callable(obj) or isinstance(obj, tuple), dotted


def test_one_citation_style() -> None:
    bad = []
    for path in sorted((ROOT / "pvtool").rglob("*.py")):
        for i, line in enumerate(path.read_text().splitlines(), start=1):
            for pattern in OTHER_STYLES:
                if pattern.search(line):
                    bad.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)

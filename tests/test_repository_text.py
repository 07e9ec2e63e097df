"""The repository's text stands on its own: no line points to a past period of work by
its count or to an issue by its number (a reader can look up neither), no file cites the
design notes or the log contract that lived outside the repository, every Markdown file a
file names is in the repository (with the section it names, where it names one), and the
README and the benchmarks page stay short enough to read.

Plain text reading, nothing of pvtool is imported. The patterns are built from parts so
that this file does not match them itself.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Folders and top-level files whose text is checked.
DIRS = ("pvtool", "tests", "benchmarks", "docs", "data", ".ci")
FILES = ("pyproject.toml", "README.md", "BENCHMARKS.md")
#: The changelog records history by version: checked for outside files and Markdown
#: names, not for the history it is there to tell.
CHANGELOG = "CHANGELOG.md"
SKIP_DIRS = {"__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis", ".mypy_cache"}
BINARY_SUFFIXES = {".gz", ".png", ".pdf", ".mat", ".tdms", ".mf4", ".parquet", ".so",
                   ".pyc", ".zip", ".whl", ".h5", ".jpg", ".svg"}

_SESSION = "sess" + "ion"
#: A period of work by its count (an ordinal before the word _SESSION spells), or by the
#: word alone; an issue by its number, with or without "#".
CITATIONS = (
    re.compile(r"\b[a-z]+th " + _SESSION + r"\b", re.IGNORECASE),
    re.compile(r"\b" + _SESSION + r"s?\b", re.IGNORECASE),
    re.compile(r"\biss" + r"ues? #?[0-9]+", re.IGNORECASE),
)
#: pytest's and subprocess's own uses of that word, not a period of work.
NOT_CITATIONS = (f'scope="{_SESSION}"', f"scope='{_SESSION}'", f"start_new_{_SESSION}")
#: Files outside the repository that earlier notes cited.
OUTSIDE = ("DESIGN" + ".md", "RIG_LOG_FORMAT" + ".md", ".." + "/shared")
#: A Markdown file named in text: a bare name or a relative path (not part of a URL).
MARKDOWN = re.compile(r"(?<![\w./:-])((?:[\w-]+/)*[\w-]+\.md)\b")
#: A cited section: the docs page, a comma and the section's heading in double quotes
#: (escaped inside a string literal), its words possibly wrapped onto a comment's next line.
SECTION = re.compile(r"\bdocs/([\w-]+\.md),\s*(?:#:?\s*)?\\?\"([^\"\\]{1,100}?)\\?\"")
MAX_LINES = 300


def _text_files(include_changelog: bool) -> list[Path]:
    """The checked files that hold text (symlinks and binary files left out)."""
    out = [ROOT / f for f in FILES + ((CHANGELOG,) if include_changelog else ())]
    for d in DIRS:
        for top, dirs, names in os.walk(ROOT / d):
            dirs[:] = sorted(x for x in dirs if x not in SKIP_DIRS
                             and not x.endswith(".egg-info"))
            out += [Path(top) / n for n in sorted(names)]
    return [p for p in out if p.is_file() and not p.is_symlink()
            and p.suffix.lower() not in BINARY_SUFFIXES and _read(p) is not None]


def _read(path: Path) -> str | None:
    """The file's text, or None for a file that is not UTF-8 text."""
    data = path.read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def _where(path: Path, line: int) -> str:
    return f"{path.relative_to(ROOT).as_posix()}:{line}"


def citation_problems(paths: list[Path]) -> list[str]:
    """``file:line: text`` of every line that matches one of :data:`CITATIONS`."""
    out = []
    for path in paths:
        for i, line in enumerate((_read(path) or "").splitlines(), 1):
            bare = line
            for ok in NOT_CITATIONS:
                bare = bare.replace(ok, "")
            if any(p.search(bare) for p in CITATIONS):
                out.append(f"{_where(path, i)}: {line.strip()}")
    return out


def outside_problems(paths: list[Path]) -> list[str]:
    """``file:line: text`` of every line that cites a file outside the repository."""
    out = []
    for path in paths:
        for i, line in enumerate((_read(path) or "").splitlines(), 1):
            if any(name in line for name in OUTSIDE):
                out.append(f"{_where(path, i)}: {line.strip()}")
    return out


def _markdown_exists(name: str, cited_in: Path) -> bool:
    """A name with folders is relative to the top level or to the citing file; a bare name
    is a top-level file or one of docs/."""
    if "/" in name:
        return (ROOT / name).is_file() or (cited_in.parent / name).is_file()
    return (ROOT / name).is_file() or (ROOT / "docs" / name).is_file()


def markdown_problems(paths: list[Path]) -> list[str]:
    """``file:line: name`` of every Markdown file named that the repository lacks."""
    out = []
    for path in paths:
        for i, line in enumerate((_read(path) or "").splitlines(), 1):
            out += [f"{_where(path, i)}: {m.group(1)} does not exist"
                    for m in MARKDOWN.finditer(line) if not _markdown_exists(m.group(1), path)]
    return out


def _headings(doc: Path) -> set[str]:
    return {m.group(1).strip() for m in re.finditer(r"^#{2,3} +(.+)$", doc.read_text(),
                                                    re.MULTILINE)}


def section_problems(paths: list[Path]) -> list[str]:
    """``file:line: citation`` of every cited section that its (existing) document lacks
    as a heading (a missing document is :func:`markdown_problems`'s)."""
    out = []
    for path in paths:
        text = _read(path) or ""
        for m in SECTION.finditer(text):
            doc = ROOT / "docs" / m.group(1)
            section = re.sub(r"\s*\n\s*(?:#:?\s*)?", " ", m.group(2)).strip()
            if doc.is_file() and section not in _headings(doc):
                out.append(f"{_where(path, text.count(chr(10), 0, m.start()) + 1)}: "
                           f"docs/{m.group(1)} has no section {section!r}")
    return out


def _report(problems: list[str]) -> str:
    return f"{len(problems)} line(s):\n" + "\n".join(problems)


def test_no_line_cites_a_work_period_or_an_issue_number() -> None:
    problems = citation_problems(_text_files(include_changelog=False))
    assert not problems, _report(problems)


def test_no_file_cites_a_file_outside_the_repository() -> None:
    problems = outside_problems(_text_files(include_changelog=True))
    assert not problems, _report(problems)


def test_every_markdown_file_named_exists() -> None:
    problems = markdown_problems(_text_files(include_changelog=True))
    assert not problems, _report(problems)


def test_every_cited_docs_section_exists() -> None:
    problems = section_problems(_text_files(include_changelog=True))
    assert not problems, _report(problems)


@pytest.mark.parametrize("name", ["README.md", "BENCHMARKS.md"])
def test_top_level_page_is_short(name: str) -> None:
    n = len((ROOT / name).read_text().splitlines())
    assert n <= MAX_LINES, f"{name}:{n}: {n} lines, more than {MAX_LINES}"

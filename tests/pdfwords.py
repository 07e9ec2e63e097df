"""Word boxes of a PDF (``pdftotext -bbox``) and the checks of a page that fits: every
word inside the text area (the page minus its margins, above the footer) and no two
words drawn on each other (tick labels of figures are words too).

Coordinates are PDF points from the page's top-left corner, as pdftotext gives them.
"""

from __future__ import annotations

import html
import re
import subprocess
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

from pvtool.report.pdf import FOOTER_Y, MARGIN_TOP, MARGIN_X

_PAGE = re.compile(r'<page width="([\d.]+)" height="([\d.]+)">(.*?)</page>', re.S)
_WORD = re.compile(r'<word xMin="([\d.-]+)" yMin="([\d.-]+)" xMax="([\d.-]+)" '
                   r'yMax="([\d.-]+)">(.*?)</word>', re.S)
_FOOTER = re.compile(r"^pvtool \S+ report, generated \S+ page \d+$")
#: Slack of the checks, pt: a glyph's box as pdftotext measures it (the font's ascent
#: and descent) reaches a little past where matplotlib places the text.
TOLERANCE = 1.5
#: Lowest a word of the body may reach, in from the page's bottom: the footer line's
#: top with a gap.
BODY_FLOOR_IN = FOOTER_Y + 0.15


@dataclass(frozen=True)
class Word:
    page: int
    text: str
    x0: float
    y0: float
    x1: float
    y1: float

    def overlap(self, other: Word) -> tuple[float, float]:
        """Width and height (pt) of the intersection of the two boxes."""
        return (min(self.x1, other.x1) - max(self.x0, other.x0),
                min(self.y1, other.y1) - max(self.y0, other.y0))


def page_words(pdf: Path) -> tuple[tuple[float, float], list[list[Word]]]:
    """Page size (pt) and the words of each page."""
    out = subprocess.run(["pdftotext", "-bbox", str(pdf), "-"], capture_output=True,
                         text=True, timeout=300, check=True).stdout
    pages, size = [], (0.0, 0.0)
    for n, (w, h, body) in enumerate(_PAGE.findall(out), start=1):
        size = (float(w), float(h))
        pages.append([Word(n, html.unescape(t), float(a), float(b), float(c), float(d))
                      for a, b, c, d, t in _WORD.findall(body)])
    return size, pages


def _split_footer(words: list[Word], height: float) -> tuple[list[Word], list[Word]]:
    """The page's body words and the words below :data:`BODY_FLOOR_IN`."""
    floor = height - BODY_FLOOR_IN * 72
    body = [w for w in words if w.y1 <= floor + TOLERANCE]
    return body, [w for w in words if w.y1 > floor + TOLERANCE]


def page_problems(words: list[Word], size: tuple[float, float]) -> list[str]:
    """What does not fit on one page: words past a margin, under the footer (or a
    footer that is not the footer), words drawn on each other."""
    W, H = size
    body, low = _split_footer(words, H)
    problems = []
    footer = " ".join(w.text for w in sorted(low, key=lambda w: w.x0))
    if not _FOOTER.match(footer):
        problems.append(f"under the footer line: {footer!r}")
    left, right, top = MARGIN_X * 72, W - MARGIN_X * 72, MARGIN_TOP * 72
    for w in body:  # a box's top is the font's ascent: a fifth of its height above caps
        cap_top = w.y0 + 0.2 * (w.y1 - w.y0)
        if w.x0 < left - TOLERANCE or w.x1 > right + TOLERANCE or cap_top < top - TOLERANCE:
            problems.append(f"past a margin: {w.text!r} at ({w.x0:.0f}, {w.y0:.0f}, "
                            f"{w.x1:.0f}, {w.y1:.0f})")
    for a, b in combinations(body, 2):
        dx, dy = a.overlap(b)
        if dx > TOLERANCE and dy > max(TOLERANCE, 0.3 * min(a.y1 - a.y0, b.y1 - b.y0)):
            problems.append(f"drawn on each other: {a.text!r} and {b.text!r} at "
                            f"({a.x0:.0f}, {a.y0:.0f})")
    return problems


def pdf_problems(pdf: Path) -> dict[int, list[str]]:
    """:func:`page_problems` of every page that has some, by page number."""
    size, pages = page_words(pdf)
    out = {}
    for n, words in enumerate(pages, start=1):
        p = page_problems(words, size)
        if p:
            out[n] = p
    return out

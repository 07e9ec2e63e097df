"""Tables of the PDF report measured before they are drawn, and drawn where they fit.

:func:`table_blocks` lays a :class:`~pvtool.report.tables.Table` out for a width: its font
shrinks down to :data:`FONT_FLOOR`; a table still too wide is split by columns, each
part repeating the identifying columns (the first, and the text columns right after it),
and a cell too wide for any part is wrapped narrower. :class:`Flow` places blocks from
the top of a page down to its floor and continues a block that does not fit on a new
page, with its header repeated; a title is never left without its header and first
rows under it.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from dataclasses import dataclass

from matplotlib import rcParams
from matplotlib.figure import Figure, SubFigure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.textpath import TextToPath

from pvtool.report import tables as T

#: Smallest font a table shrinks to before it is split by columns, pt.
FONT_FLOOR = 5.5
#: Horizontal padding of table cells, in.
_PAD = 0.05
_HEADER_BG = "#EEEEEE"
_ZEBRA = "#F5F7FA"
_RULE = "#666666"
_T2P = TextToPath()
#: Body rows a table's title and header keep under them on a page (fewer when the
#: table has fewer).
KEEP_ROWS = 3


def text_w(s: str, fs: float, bold: bool = False) -> float:
    """Width of ``s`` at ``fs`` pt in the report's font, in."""
    if not s:
        return 0.0
    prop = FontProperties(family=rcParams["font.family"], size=fs,
                          weight="bold" if bold else "normal")
    return _T2P.get_text_width_height_descent(s, prop, ismath=False)[0] / 72.0


def wrap_w(s: str, w: float, fs: float, bold: bool = False) -> list[str]:
    """``s`` in lines at most ``w`` in wide (a longer word stays whole)."""
    lines = [""]
    for word in s.split():
        trial = f"{lines[-1]} {word}".strip()
        if text_w(trial, fs, bold) > w and lines[-1]:
            lines.append(word)
        else:
            lines[-1] = trial
    return lines


class Canvas:
    """Drawing on a figure or sub-figure in inches from its lower-left corner."""

    def __init__(self, container: Figure | SubFigure) -> None:
        self.container = container
        dpi = container.figure.dpi
        self.W, self.H = container.bbox.width / dpi, container.bbox.height / dpi
        self.tr = container.transSubfigure

    def text(self, x: float, y: float, s: str, **kw) -> None:
        self.container.text(x / self.W, y / self.H, s, transform=self.tr, **kw)

    def rule(self, x0: float, x1: float, y: float, lw: float, color: str) -> None:
        self.container.add_artist(Line2D([x0 / self.W, x1 / self.W], [y / self.H, y / self.H],
                                         transform=self.tr, lw=lw, color=color))

    def band(self, x0: float, width: float, y: float, h: float, color: str) -> None:
        """A filled band ``h`` high below ``y``."""
        self.container.add_artist(Rectangle((x0 / self.W, (y - h) / self.H), width / self.W,
                                            h / self.H, transform=self.tr, facecolor=color,
                                            edgecolor="none"))


def _column_head(column: str, body_w: float, fs: float) -> list[str]:
    """Header lines of a column: wrapped at 12 characters (or the longest word), widened
    up to the body width when that saves lines."""
    chars = max(12, max((len(w) for w in column.split()), default=1))
    head = textwrap.wrap(column, chars) or [""]
    while len(head) > 1:
        joined = textwrap.wrap(column, chars + 4)
        if max(text_w(h, fs, True) for h in joined) > max(
                body_w, max(text_w(h, fs, True) for h in head)):
            break
        head, chars = joined, chars + 4
    return head


def _natural(columns, cells, fs: float) -> list[float]:
    """Natural width of each column at ``fs`` pt, in."""
    nat = []
    for j, column in enumerate(columns):
        body_w = max([text_w(ln, fs, j == 0) for r in cells for ln in r[j]] + [0.15])
        head = _column_head(column, body_w, fs)
        nat.append(max(body_w, max(text_w(h, fs, True) for h in head)) + 2 * _PAD)
    return nat


@dataclass(frozen=True)
class Block:
    """A table (or a part of its columns) laid out: font size, column widths, wrapped
    header and cell lines; drawn with :meth:`Flow.block`."""

    title: str
    heads: list[list[str]]
    cells: list[list[list[str]]]
    widths: list[float]
    numeric: tuple[bool, ...]
    fs: float
    note: str

    @property
    def line_h(self) -> float:
        return 1.3 * self.fs / 72.0

    def title_h(self) -> float:
        return 1.6 * self.line_h if self.title else 0.0

    def head_h(self) -> float:
        return max(len(h) for h in self.heads) * self.line_h + 0.06

    def row_h(self, i: int) -> float:
        return max(len(x) for x in self.cells[i]) * self.line_h + 0.04

    def note_lines(self, width: float) -> list[str]:
        return wrap_w(self.note, width, self.fs - 0.5) if self.note else []

    def note_h(self, width: float) -> float:
        n = len(self.note_lines(width))
        return 0.07 + n * 1.2 * (self.fs - 0.5) / 72.0 if n else 0.0


def _key_columns(table: T.Table, numeric: tuple[bool, ...]) -> int:
    """How many leading columns identify a row: the first and the text columns after it."""
    k = 1
    while k < len(table.columns) - 1 and not numeric[k]:
        k += 1
    return k


def _groups(nat: list[float], keys: int, width: float) -> list[list[int]]:
    """Column indices of each part: the ``keys`` columns, then the others in as few
    parts as fit, of about as many columns each."""
    base = sum(nat[:keys])
    groups, cur, w = [], [], base
    for j in range(keys, len(nat)):
        if cur and w + nat[j] > width:
            groups.append(cur)
            cur, w = [], base
        cur.append(j)
        w += nat[j]
    groups.append(cur)
    rest = list(range(keys, len(nat)))
    size = -(-len(rest) // len(groups))
    even = [rest[i:i + size] for i in range(0, len(rest), size)]
    if len(even) == len(groups) and all(base + sum(nat[j] for j in g) <= width for g in even):
        groups = even
    return [list(range(keys)) + g for g in groups]


def _narrow(cells, columns, j: int, fs: float, avail: float) -> None:
    """Wrap column ``j``'s cells (in place) so that its widest line fits ``avail`` in."""
    widest = max(text_w(ln, fs, j == 0) for r in cells for ln in r[j])
    if widest <= avail:
        return
    longest = max(len(ln) for r in cells for ln in r[j])
    chars = max(4, int(longest * avail / widest))
    for r in cells:
        r[j] = [p for ln in r[j] for p in textwrap.wrap(ln, chars)] or [""]


def table_blocks(table: T.Table, width: float, fontsize: float = 7.5,
                 max_chars: int = 48, title: bool = True) -> list[Block]:
    """``table`` laid out at most ``width`` in wide: one block, or one per part of its
    columns when it is too wide at :data:`FONT_FLOOR` (the note under the last)."""
    numeric = table.numeric_columns()
    cells = [[textwrap.wrap(x, max_chars) or [""] for x in r] for r in table.rows]
    fs = fontsize
    nat = _natural(table.columns, cells, fs)
    while sum(nat) > width and fs > FONT_FLOOR:
        fs = max(FONT_FLOOR, fs * width / sum(nat) * 0.98)
        nat = _natural(table.columns, cells, fs)
    keys = _key_columns(table, numeric)
    groups = _groups(nat, keys, width) if sum(nat) > width else [list(range(len(nat)))]
    for g in groups:  # a part still too wide: wrap its widest cells narrower
        while sum(nat[j] for j in g) > width * 1.001:
            j = max(g, key=lambda k: nat[k])
            _narrow(cells, table.columns, j, fs, width - sum(nat[k] for k in g if k != j)
                    - 2 * _PAD)
            new = _natural(table.columns, cells, fs)
            if new[j] >= nat[j]:
                break
            nat = new
    blocks = []
    for n, g in enumerate(groups):
        ws = [nat[j] for j in g]
        extra = max(width - sum(ws), 0.0) / len(ws)
        ws = [w + extra for w in ws]
        cols = [table.columns[j] for j in g]
        name = table.title if n == 0 else f"{table.title} (continued)"
        blocks.append(Block(
            name if title else "", [wrap_w(c, w - 2 * _PAD, fs, True) for c, w in
                                    zip(cols, ws, strict=True)],
            [[r[j] for j in g] for r in cells], ws, tuple(numeric[j] for j in g), fs,
            table.note if n == len(groups) - 1 else ""))
    return blocks


def _draw_row(c: Canvas, texts: list[list[str]], x0: float, y: float, b: Block,
              header: bool) -> None:
    """One row of cells (their lines) from ``y`` down, numbers right-aligned; header cells
    and the first column bold."""
    x = x0
    for j, lines in enumerate(texts):
        w = b.widths[j]
        tx, ha = (x + w - _PAD, "right") if b.numeric[j] else (x + _PAD, "left")
        c.text(tx, y, "\n".join(lines), fontsize=b.fs, va="top", ha=ha, ma=ha,
               fontweight="bold" if header or j == 0 else "normal", linespacing=1.15)
        x += w


def draw_rows(c: Canvas, b: Block, x0: float, y: float, rows: range, title: str) -> float:
    """``title`` (when not empty), the header and the ``rows`` of ``b`` from ``y`` down;
    return the bottom (in)."""
    total = sum(b.widths)
    if title:
        c.text(x0, y, title, fontsize=b.fs + 1.5, fontweight="bold", va="top")
        y -= b.title_h()
    hh = b.head_h()
    c.band(x0, total, y, hh, _HEADER_BG)
    _draw_row(c, b.heads, x0, y - 0.03, b, header=True)
    y -= hh
    c.rule(x0, x0 + total, y, 0.9, _RULE)
    for i in rows:
        rh = b.row_h(i)
        if i % 2 == 1:
            c.band(x0, total, y, rh, _ZEBRA)
        _draw_row(c, b.cells[i], x0, y - 0.02, b, header=False)
        y -= rh
    c.rule(x0, x0 + total, y, 0.9, _RULE)
    return y


def draw_note(c: Canvas, b: Block, x0: float, y: float, width: float) -> float:
    """The note of ``b`` under it, in italics; return the bottom (in)."""
    lines = b.note_lines(width)
    nfs = b.fs - 0.5
    c.text(x0, y - 0.05, "\n".join(lines), fontsize=nfs, va="top", color="#444444",
           style="italic", linespacing=1.2)
    return y - b.note_h(width)


def block_height(b: Block, width: float) -> float:
    """Height of the whole of ``b`` with its title and note, in."""
    return (b.title_h() + b.head_h() + sum(b.row_h(i) for i in range(len(b.cells)))
            + b.note_h(width))


class Flow:
    """Content placed from ``y`` (in from the page's bottom) down to ``floor``, on
    ``first`` and then on pages ``new_page()`` makes, starting at ``top``."""

    def __init__(self, first: Figure, y: float, new_page: Callable[[], Figure], top: float,
                 floor: float) -> None:
        self.pages, self.y = [first], y
        self.new_page, self.top, self.floor = new_page, top, floor
        self._canvas = Canvas(first)

    @property
    def canvas(self) -> Canvas:
        return self._canvas

    def break_page(self) -> None:
        self.pages.append(self.new_page())
        self._canvas = Canvas(self.pages[-1])
        self.y = self.top

    def keep(self, h: float) -> None:
        """A new page unless ``h`` in fit above the floor (or the page is still empty)."""
        if self.y - h < self.floor and self.y < self.top - 1e-9:
            self.break_page()

    def text_lines(self, lines: list[str], x: float, step: float,
                   again: tuple[str, float, float] | None = None, **kw) -> None:
        """``lines`` one under the other, ``step`` in apart (``va="top"``); ``again``:
        (heading, its x, its height) drawn first on each page the lines continue on."""
        for line in lines:
            n = len(self.pages)
            self.keep(step)
            if again is not None and len(self.pages) > n:
                self.canvas.text(again[1], self.y, again[0], fontsize=9, fontweight="bold",
                                 va="top")
                self.y -= again[2]
            self.canvas.text(x, self.y, line, va="top", **kw)
            self.y -= step

    def block(self, b: Block, x0: float, width: float, gap: float = 0.25) -> None:
        """``b`` from the current ``y``: as many rows as fit, the rest on the next pages
        under the title (continued) and the header again; then ``gap`` in of space."""
        n, i, title = len(b.cells), 0, b.title
        while True:
            k = min(KEEP_ROWS, n - i)
            need = (b.title_h() if title else 0.0) + b.head_h() + sum(
                b.row_h(r) for r in range(i, i + k)) + (b.note_h(width) if i + k == n else 0)
            self.keep(need)
            room = self.y - self.floor - (b.title_h() if title else 0.0) - b.head_h()
            j = i + 1  # on a fresh page at least one row, whatever its height
            room -= b.row_h(i) if i < n else 0.0
            while j < n and b.row_h(j) + (b.note_h(width) if j == n - 1 else 0) <= room:
                room -= b.row_h(j)
                j += 1
            self.y = draw_rows(self.canvas, b, x0, self.y, range(i, min(j, n)), title)
            i = j
            if i >= n:
                break
            self.break_page()
            title = f"{b.title} (continued)" if b.title and "(continued)" not in b.title \
                else b.title
        if b.note:
            self.keep(b.note_h(width))
            self.y = draw_note(self.canvas, b, x0, self.y, width)
        self.y -= gap

    def table(self, table: T.Table, x0: float, width: float, fontsize: float = 7.5,
              max_chars: int = 48, gap: float = 0.25) -> None:
        """``table`` laid out for ``width`` (:func:`table_blocks`), its parts in turn."""
        for b in table_blocks(table, width, fontsize, max_chars):
            self.block(b, x0, width, gap)

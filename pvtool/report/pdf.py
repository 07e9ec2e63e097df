"""The report as a PDF (matplotlib ``PdfPages``, A4 portrait): one page per
:class:`~pvtool.report.sections.Page` of the report's sections, laid out by its
``layout``: the title page (provenance, controllers, the summary and savings tables, the
contents and the notices), figure pages (figures on top, tables under them) and table
pages (the identification's flow tables, the input files).

Deterministic: ``CreationDate`` is not written, the only date is ``generated``. The
identification's wall times are not shown: they differ from run to run, and the same
inputs must give the same report bytes (they stay in summary.json).
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterable, Iterator
from dataclasses import replace
from pathlib import Path

from matplotlib import rcParams
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure, SubFigure
from matplotlib.font_manager import FontProperties
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.textpath import TextToPath

from pvtool.report import tables as T
from pvtool.report.build import ReportInputs
from pvtool.report.provenance import provenance_rows
from pvtool.report.sections import (
    REPORT_TITLE,
    FigureItem,
    Page,
    TableItem,
    report_sections,
)
from pvtool.report.style import (
    A4_PAGE_IN,
    CONTROLLER_COLORS,
    controller_label,
    freeze_layout,
    report_style,
)

#: Page margins, in.
MARGIN_X = 0.5
MARGIN_TOP = 0.45
_HEADER_BG = "#EEEEEE"
_ZEBRA = "#F5F7FA"
_RULE = "#666666"


def _size_in(container: Figure | SubFigure) -> tuple[float, float]:
    dpi = container.figure.dpi
    return container.bbox.width / dpi, container.bbox.height / dpi


class _Canvas:
    """Drawing on a figure or sub-figure in inches from its lower-left corner, with text
    measured as drawn (font of the report style)."""

    def __init__(self, container: Figure | SubFigure) -> None:
        self.container = container
        self.W, self.H = _size_in(container)
        self.tr = container.transSubfigure
        self.t2p = TextToPath()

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

    def text_w(self, s: str, fs: float, bold: bool) -> float:
        """Width of ``s`` at ``fs`` pt, in."""
        if not s:
            return 0.0
        prop = FontProperties(family=rcParams["font.family"], size=fs,
                              weight="bold" if bold else "normal")
        return self.t2p.get_text_width_height_descent(s, prop, ismath=False)[0] / 72.0

    def wrap_w(self, s: str, w: float, fs: float, bold: bool) -> list[str]:
        """``s`` in lines at most ``w`` in wide (a longer word stays whole)."""
        lines = [""]
        for word in s.split():
            trial = f"{lines[-1]} {word}".strip()
            if self.text_w(trial, fs, bold) > w and lines[-1]:
                lines.append(word)
            else:
                lines[-1] = trial
        return lines


#: Horizontal padding of table cells, in.
_PAD = 0.05


def _column_head(c: _Canvas, column: str, body_w: float, fs: float) -> list[str]:
    """Header lines of a column: wrapped at 12 characters (or the longest word), widened
    up to the body width when that saves lines."""
    chars = max(12, max((len(w) for w in column.split()), default=1))
    head = textwrap.wrap(column, chars) or [""]
    while len(head) > 1:
        joined = textwrap.wrap(column, chars + 4)
        if max(c.text_w(h, fs, True) for h in joined) > max(
                body_w, max(c.text_w(h, fs, True) for h in head)):
            break
        head, chars = joined, chars + 4
    return head


def _fit_columns(c: _Canvas, columns: tuple[str, ...], cells: list[list[list[str]]],
                 fontsize: float, width: float) -> tuple[float, list[float]]:
    """Font size (shrunk from ``fontsize`` until the natural widths fit ``width``, down to
    5 pt) and column widths (the spare width shared out), in."""
    fs = fontsize
    for _ in range(10):
        nat = []
        for j, column in enumerate(columns):
            body_w = max([c.text_w(ln, fs, j == 0) for r in cells for ln in r[j]] + [0.15])
            head = _column_head(c, column, body_w, fs)
            nat.append(max(body_w, max(c.text_w(h, fs, True) for h in head)) + 2 * _PAD)
        if sum(nat) <= width or fs <= 5.0:
            break
        fs = max(5.0, fs * width / sum(nat) * 0.98)
    extra = max(width - sum(nat), 0.0) / len(columns)
    return fs, [w + extra for w in nat]


def _draw_row(c: _Canvas, texts: list[list[str]], x0: float, y: float, widths: list[float],
              numeric: tuple[bool, ...], fs: float, header: bool) -> None:
    """One row of cells (their lines) from ``y`` down, numbers right-aligned; header cells
    and the first column bold."""
    x = x0
    for j, lines in enumerate(texts):
        tx, ha = (x + widths[j] - _PAD, "right") if numeric[j] else (x + _PAD, "left")
        c.text(tx, y, "\n".join(lines), fontsize=fs, va="top", ha=ha, ma=ha,
               fontweight="bold" if header or j == 0 else "normal", linespacing=1.15)
        x += widths[j]


def _draw_note(c: _Canvas, note: str, x0: float, y: float, width: float, fs: float) -> float:
    """A table's note under it, in italics; return the bottom (in)."""
    y -= 0.05
    nfs = fs - 0.5
    lines = c.wrap_w(note, width, nfs, False)
    c.text(x0, y, "\n".join(lines), fontsize=nfs, va="top", color="#444444",
           style="italic", linespacing=1.2)
    return y - (len(lines) * 1.2 * nfs / 72.0 + 0.02)


def draw_table(container: Figure | SubFigure, table: T.Table, x0: float, y_top: float,
               width: float, fontsize: float = 7.5, max_chars: int = 48,
               title: bool = True) -> float:
    """Draw ``table`` with its top-left corner at (``x0``, ``y_top``) in inches from the
    container's lower-left corner, at most ``width`` inches wide (the font shrinks to fit,
    down to 5 pt; cell text wrapped at ``max_chars``); return the bottom (in)."""
    c = _Canvas(container)
    numeric = table.numeric_columns()
    cells = [[textwrap.wrap(x, max_chars) or [""] for x in r] for r in table.rows]
    fs, widths = _fit_columns(c, table.columns, cells, fontsize, width)
    total = sum(widths)
    heads = [c.wrap_w(col, w - 2 * _PAD, fs, True)
             for col, w in zip(table.columns, widths, strict=True)]
    line_h = 1.3 * fs / 72.0
    y = y_top
    if title:
        c.text(x0, y, table.title, fontsize=fs + 1.5, fontweight="bold", va="top")
        y -= 1.6 * line_h
    hh = max(len(h) for h in heads) * line_h + 0.06
    c.band(x0, total, y, hh, _HEADER_BG)
    _draw_row(c, heads, x0, y - 0.03, widths, numeric, fs, header=True)
    y -= hh
    c.rule(x0, x0 + total, y, 0.9, _RULE)
    for i, r in enumerate(cells):
        rh = max(len(x) for x in r) * line_h + 0.04
        if i % 2 == 1:
            c.band(x0, total, y, rh, _ZEBRA)
        _draw_row(c, r, x0, y - 0.02, widths, numeric, fs, header=False)
        y -= rh
    c.rule(x0, x0 + total, y, 0.9, _RULE)
    if table.note:
        y = _draw_note(c, table.note, x0, y, width, fs)
    return y


def _page(fig_height_in: float | None = None) -> tuple[Figure, SubFigure | None]:
    """An A4 page and, with ``fig_height_in``, a sub-figure of that height below the top
    margin, inside the side margins, laid out by constrained layout."""
    W, H = A4_PAGE_IN
    if fig_height_in is None:
        return Figure(figsize=A4_PAGE_IN), None
    page = Figure(figsize=A4_PAGE_IN, layout=ConstrainedLayoutEngine(w_pad=0.02, h_pad=0.02))
    rows = page.subfigures(3, 1, height_ratios=(MARGIN_TOP, fig_height_in,
                                                H - MARGIN_TOP - fig_height_in))
    cols = rows[1].subfigures(1, 3, width_ratios=(MARGIN_X, W - 2 * MARGIN_X, MARGIN_X))
    return page, cols[1]


def _footer(page: Figure, inputs: ReportInputs, n: int) -> None:
    W, _ = A4_PAGE_IN
    page.text(MARGIN_X / W, 0.2 / A4_PAGE_IN[1], f"pvtool {inputs.report_version} report, "
              f"generated {inputs.generated}", fontsize=6.5, color="#666666")
    page.text(1 - MARGIN_X / W, 0.2 / A4_PAGE_IN[1], f"page {n}", fontsize=6.5,
              color="#666666", ha="right")


def _tables(page: Page) -> list[TableItem]:
    return [i for i in page.items if isinstance(i, TableItem)]


def _title_page(inputs: ReportInputs, spec: Page, contents: list[str]) -> Figure:
    """Title, provenance, controllers and their colours, the tables of ``spec``, the
    contents and the notices."""
    m = inputs.matrix
    page, _ = _page()
    W, H = A4_PAGE_IN
    x, y, w = MARGIN_X, H - MARGIN_TOP - 0.2, W - 2 * MARGIN_X
    page.text(x / W, y / H, REPORT_TITLE, fontsize=16, fontweight="bold", va="top")
    y -= 0.45
    meta = provenance_rows(inputs)
    for k, v in meta:
        page.text(x / W, y / H, f"{k}:", fontsize=8, fontweight="bold", va="top")
        for line in textwrap.wrap(v, 105) or [""]:
            page.text((x + 1.15) / W, y / H, line, fontsize=8, va="top")
            y -= 0.17
    y -= 0.1
    page.text(x / W, y / H, "Controllers (colours used in all figures):", fontsize=8,
              fontweight="bold", va="top")
    for c in m.controllers:
        if c not in CONTROLLER_COLORS:
            continue
        page.add_artist(Rectangle(((x + 2.6) / W, (y - 0.11) / H), 0.11 / W, 0.11 / H,
                                  facecolor=CONTROLLER_COLORS[c], edgecolor="none"))
        page.text((x + 2.78) / W, y / H, f"{controller_label(c)} ({c})", fontsize=8,
                  va="top")
        y -= 0.17
    y -= 0.25
    for item in _tables(spec):
        y = draw_table(page, item.table, x, y, w, fontsize=item.fontsize,
                       max_chars=item.max_chars) - 0.25
    page.text(x / W, y / H, "Contents", fontsize=9, fontweight="bold", va="top")
    y -= 0.2
    for line in contents:
        page.text((x + 0.1) / W, y / H, line, fontsize=8, va="top")
        y -= 0.16
    for n in inputs.notices:
        y -= 0.1
        for line in textwrap.wrap(f"Notice: {n}", 120):
            page.text(x / W, y / H, line, fontsize=7.5, va="top", color="#8a5a00")
            y -= 0.15
    return page


def _figures_page(spec: Page) -> Figure:
    """The figures of ``spec`` one under the other below the top margin (each its
    ``pdf_height``), the tables under them at full width."""
    figs = [i for i in spec.items if isinstance(i, FigureItem)]
    height = sum(f.pdf_height for f in figs)
    page, sub = _page(height if figs else None)
    if len(figs) == 1 and not spec.stacked:
        figs[0].draw(fig=sub)
    elif figs:
        subs = sub.subfigures(len(figs), 1, height_ratios=[f.pdf_height for f in figs],
                              squeeze=False)[:, 0]
        for part, f in zip(subs, figs, strict=True):
            f.draw(fig=part)
    W, H = A4_PAGE_IN
    y = H - MARGIN_TOP - height - 0.15
    if not _tables(spec):  # pages with tables are full; their tables say what is shown
        _captions(page, figs, y)
    for item in _tables(spec):
        y = draw_table(page, item.table, MARGIN_X, y, W - 2 * MARGIN_X, fontsize=item.fontsize,
                       max_chars=item.max_chars) - 0.2
    return page


#: Lowest a caption may reach on a page, in from its bottom (the footer is below it).
CAPTION_FLOOR = 0.5


def _captions(page: Figure, figs: list[FigureItem], y: float, fs: float = 7.5) -> float:
    """The figures' captions (the HTML report's) from ``y`` (in) down, each where it fits
    above :data:`CAPTION_FLOOR`, numbered from the top when there are several; return
    the bottom (in)."""
    c = _Canvas(page)
    W, _ = A4_PAGE_IN
    for k, f in enumerate(figs, start=1):
        text = f"Figure {k} (from the top): {f.caption}" if len(figs) > 1 else f.caption
        lines = c.wrap_w(text, W - 2 * MARGIN_X, fs, False)
        h = len(lines) * 1.2 * fs / 72.0
        if y - h < CAPTION_FLOOR:
            break
        c.text(MARGIN_X, y, "\n".join(lines), fontsize=fs, va="top", color="#444444",
               linespacing=1.2)
        y -= h + 0.08
    return y


def _tables_page(spec: Page) -> Figure:
    """The heading and intro of ``spec``, its half-width tables in two columns (with
    their short headers), then its full-width tables."""
    page, _ = _page()
    W, H = A4_PAGE_IN
    top = H - MARGIN_TOP
    page.text(MARGIN_X / W, top / H, spec.heading, fontsize=11, fontweight="bold", va="top")
    y = top - 0.4
    if spec.intro:
        page.text(MARGIN_X / W, (top - 0.3) / H, spec.intro, fontsize=8, va="top")
        y = top - 0.6
    gap = 0.25
    col_w = (W - 2 * MARGIN_X - gap) / 2
    y_col = [y] * 2
    half = [i for i in _tables(spec) if i.half_width]
    for k, item in enumerate(half):
        j = k % 2
        tab = item.table
        if tab.short_columns is not None:
            tab = replace(tab, columns=tab.short_columns)
        y_col[j] = draw_table(page, tab, MARGIN_X + j * (col_w + gap), y_col[j], col_w,
                              fontsize=item.fontsize, max_chars=item.max_chars) - 0.25
    y = min(y_col)
    for item in _tables(spec):
        if not item.half_width:
            y = draw_table(page, item.table, MARGIN_X, y, W - 2 * MARGIN_X,
                           fontsize=item.fontsize, max_chars=item.max_chars) - 0.25
    return page


def _pages(inputs: ReportInputs) -> list[Page]:
    return [p for section in report_sections(inputs) for p in section.pages]


def _contents(pages: list[Page]) -> list[str]:
    return [f"page {i}: {p.title}" for i, p in enumerate(pages, start=1)]


def contents(inputs: ReportInputs) -> list[str]:
    """Page list of the PDF, ``"page n: title"`` (matches :func:`report_pages`)."""
    return _contents(_pages(inputs))


def page_figure(spec: Page) -> Figure:
    """The A4 figure of a ``tables`` or ``figures`` page."""
    return _tables_page(spec) if spec.layout == "tables" else _figures_page(spec)


def report_pages(inputs: ReportInputs) -> Iterator[Figure]:
    """Yield the report's pages (A4 figures) in order, one per
    :class:`~pvtool.report.sections.Page`; build and save them inside
    :func:`~pvtool.report.style.report_style`."""
    pages = _pages(inputs)
    lines = _contents(pages)
    for spec in pages:
        yield _title_page(inputs, spec, lines) if spec.layout == "title" \
            else page_figure(spec)


def write_pdf(inputs: ReportInputs, path: Path) -> int:
    """Write the PDF report to ``path``; return the number of pages."""
    with report_style():
        return save_pages(report_pages(inputs), path, REPORT_TITLE, inputs)


def save_pages(pages: Iterable[Figure], path: Path, title: str, inputs) -> int:
    """Save ``pages`` as a PDF titled ``title`` to ``path``, each with the footer of
    ``inputs`` (its ``report_version`` and ``generated``); the number of pages. Call
    inside :func:`~pvtool.report.style.report_style`."""
    n = 0
    meta = {"Title": title, "Creator": f"pvtool {inputs.report_version}",
            "CreationDate": None}
    with PdfPages(path, metadata=meta) as pdf:
        for page in pages:
            n += 1
            _footer(page, inputs, n)
            freeze_layout(page)
            pdf.savefig(page)
    return n

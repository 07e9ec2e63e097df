"""The report as a PDF (matplotlib ``PdfPages``, A4 portrait): the pages of each
:class:`~pvtool.report.sections.Page` of the report's sections, laid out by its
``layout``: the title page (provenance, controllers, the summary and savings tables, the
contents and the notices), figure pages (figures on top, tables under them) and table
pages (the identification's flow tables, the input files). Everything stays inside the
margins and above the footer: a table that does not fit continues on the next page with
its header repeated, one too wide is split by columns (:mod:`pvtool.report.tableflow`),
and the contents give each page's first page number.

Deterministic: ``CreationDate`` is not written, the only date is ``generated``. The
identification's wall times are not shown: they differ from run to run, and the same
inputs must give the same report bytes (they stay in summary.json).
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterable, Iterator
from dataclasses import replace
from pathlib import Path

from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure, SubFigure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.patches import Rectangle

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
from pvtool.report.tableflow import (
    Canvas,
    Flow,
    block_height,
    draw_note,
    draw_rows,
    table_blocks,
    wrap_w,
)

#: Page margins, in.
MARGIN_X = 0.5
MARGIN_TOP = 0.45
#: Baseline of the footer line, in from the page's bottom.
FOOTER_Y = 0.2
#: Lowest the body of a page reaches, in from its bottom (the footer is below it).
BODY_FLOOR = 0.5
_W, _H = A4_PAGE_IN
_TEXT_W = _W - 2 * MARGIN_X
_TOP = _H - MARGIN_TOP


def draw_table(container: Figure | SubFigure, table: T.Table, x0: float, y_top: float,
               width: float, fontsize: float = 7.5, max_chars: int = 48,
               title: bool = True) -> float:
    """Draw the whole of ``table`` with its top-left corner at (``x0``, ``y_top``) in inches
    from the container's lower-left corner, at most ``width`` inches wide (the font shrinks,
    then the columns are split into parts one under the other); return the bottom (in)."""
    c = Canvas(container)
    y = y_top
    for b in table_blocks(table, width, fontsize, max_chars, title):
        y = draw_rows(c, b, x0, y, range(len(b.cells)), b.title)
        if b.note:
            y = draw_note(c, b, x0, y, width)
    return y


def _page(fig_height_in: float | None = None) -> tuple[Figure, SubFigure | None]:
    """An A4 page and, with ``fig_height_in``, a sub-figure of that height below the top
    margin, inside the side margins, laid out by constrained layout."""
    if fig_height_in is None:
        return Figure(figsize=A4_PAGE_IN), None
    page = Figure(figsize=A4_PAGE_IN, layout=ConstrainedLayoutEngine(w_pad=0.02, h_pad=0.02))
    rows = page.subfigures(3, 1, height_ratios=(MARGIN_TOP, fig_height_in,
                                                _H - MARGIN_TOP - fig_height_in))
    cols = rows[1].subfigures(1, 3, width_ratios=(MARGIN_X, _TEXT_W, MARGIN_X))
    return page, cols[1]


def _blank() -> Figure:
    return _page()[0]


def _flow(first: Figure, y: float) -> Flow:
    return Flow(first, y, _blank, _TOP, BODY_FLOOR)


def _footer(page: Figure, inputs: ReportInputs, n: int) -> None:
    page.text(MARGIN_X / _W, FOOTER_Y / _H, f"pvtool {inputs.report_version} report, "
              f"generated {inputs.generated}", fontsize=6.5, color="#666666")
    page.text(1 - MARGIN_X / _W, FOOTER_Y / _H, f"page {n}", fontsize=6.5,
              color="#666666", ha="right")


def _tables(page: Page) -> list[TableItem]:
    return [i for i in page.items if isinstance(i, TableItem)]


def _title_pages(inputs: ReportInputs, spec: Page, contents: list[str]) -> list[Figure]:
    """Title, provenance, controllers and their colours, the tables of ``spec``, the
    contents and the notices (on the pages after the first when they do not fit)."""
    page = _blank()
    x = MARGIN_X
    y = _TOP - 0.2
    page.text(x / _W, y / _H, REPORT_TITLE, fontsize=16, fontweight="bold", va="top")
    y -= 0.45
    for k, v in provenance_rows(inputs):
        page.text(x / _W, y / _H, f"{k}:", fontsize=8, fontweight="bold", va="top")
        for line in textwrap.wrap(v, 105) or [""]:
            page.text((x + 1.15) / _W, y / _H, line, fontsize=8, va="top")
            y -= 0.17
    y -= 0.1
    page.text(x / _W, y / _H, "Controllers (colours used in all figures):", fontsize=8,
              fontweight="bold", va="top")
    for c in inputs.matrix.controllers:
        if c not in CONTROLLER_COLORS:
            continue
        page.add_artist(Rectangle(((x + 2.6) / _W, (y - 0.11) / _H), 0.11 / _W, 0.11 / _H,
                                  facecolor=CONTROLLER_COLORS[c], edgecolor="none"))
        page.text((x + 2.78) / _W, y / _H, f"{controller_label(c)} ({c})", fontsize=8,
                  va="top")
        y -= 0.17
    flow = _flow(page, y - 0.25)
    for item in _tables(spec):
        flow.table(item.table, x, _TEXT_W, item.fontsize, item.max_chars)
    flow.keep(0.2 + 0.16 * min(3, len(contents)))  # the heading with its first lines
    flow.canvas.text(x, flow.y, "Contents", fontsize=9, fontweight="bold", va="top")
    flow.y -= 0.2
    flow.text_lines(contents, x + 0.1, 0.16, again=("Contents (continued)", x, 0.2),
                    fontsize=8)
    for n in inputs.notices:
        flow.y -= 0.1
        flow.text_lines(textwrap.wrap(f"Notice: {n}", 120), x, 0.15, fontsize=7.5,
                        color="#8a5a00")
    return flow.pages


def _figures_pages(spec: Page, draw: bool = True) -> list[Figure]:
    """The figures of ``spec`` one under the other below the top margin (each its
    ``pdf_height``), the tables under them at full width, continued on the next pages
    when they do not fit; ``draw=False`` lays the pages out without drawing the
    figures (to count them)."""
    figs = [i for i in spec.items if isinstance(i, FigureItem)]
    height = sum(f.pdf_height for f in figs)
    page, sub = _page(height if figs else None)
    if not draw:
        pass
    elif len(figs) == 1 and not spec.stacked:
        figs[0].draw(fig=sub)
    elif figs:
        subs = sub.subfigures(len(figs), 1, height_ratios=[f.pdf_height for f in figs],
                              squeeze=False)[:, 0]
        for part, f in zip(subs, figs, strict=True):
            f.draw(fig=part)
    y = _TOP - height - 0.15
    if not _tables(spec):  # pages with tables are full; their tables say what is shown
        _captions(page, figs, y)
    flow = _flow(page, y)
    for item in _tables(spec):
        flow.table(item.table, MARGIN_X, _TEXT_W, item.fontsize, item.max_chars, gap=0.2)
    return flow.pages


def _captions(page: Figure, figs: list[FigureItem], y: float, fs: float = 7.5) -> float:
    """The figures' captions (the HTML report's) from ``y`` (in) down, each where it fits
    above :data:`BODY_FLOOR`, numbered from the top when there are several; return
    the bottom (in)."""
    for k, f in enumerate(figs, start=1):
        text = f"Figure {k} (from the top): {f.caption}" if len(figs) > 1 else f.caption
        lines = wrap_w(text, _TEXT_W, fs)
        h = len(lines) * 1.2 * fs / 72.0
        if y - h < BODY_FLOOR:
            break
        page.text(MARGIN_X / _W, y / _H, "\n".join(lines), fontsize=fs, va="top",
                  color="#444444", linespacing=1.2)
        y -= h + 0.08
    return y


def _tables_pages(spec: Page) -> list[Figure]:
    """The heading and intro of ``spec``, its half-width tables in two columns (with
    their short headers, a pair on the next page when it does not fit), then its
    full-width tables."""
    page = _blank()
    page.text(MARGIN_X / _W, _TOP / _H, spec.heading, fontsize=11, fontweight="bold",
              va="top")
    y = _TOP - 0.4
    if spec.intro:
        for line in wrap_w(spec.intro, _TEXT_W, 8):
            page.text(MARGIN_X / _W, (y + 0.1) / _H, line, fontsize=8, va="top")
            y -= 0.14
        y -= 0.06
    flow = _flow(page, y)
    gap = 0.25
    col_w = (_TEXT_W - gap) / 2
    half = [i for i in _tables(spec) if i.half_width]
    for k in range(0, len(half), 2):
        pair = []
        for item in half[k:k + 2]:
            tab = item.table
            if tab.short_columns is not None:
                tab = replace(tab, columns=tab.short_columns)
            pair.append(table_blocks(tab, col_w, item.fontsize, item.max_chars))
        if any(len(bs) > 1 for bs in pair) or max(
                block_height(bs[0], col_w) for bs in pair) > _TOP - BODY_FLOOR:
            for bs in pair:  # not a pair of one-part tables that fit a page: one by one
                for b in bs:
                    flow.block(b, MARGIN_X, col_w)
            continue
        flow.keep(max(block_height(bs[0], col_w) for bs in pair))
        bottoms = []
        for j, bs in enumerate(pair):
            b, x0 = bs[0], MARGIN_X + j * (col_w + gap)
            yb = draw_rows(flow.canvas, b, x0, flow.y, range(len(b.cells)), b.title)
            bottoms.append(draw_note(flow.canvas, b, x0, yb, col_w) if b.note else yb)
        flow.y = min(bottoms) - 0.25
    for item in _tables(spec):
        if not item.half_width:
            flow.table(item.table, MARGIN_X, _TEXT_W, item.fontsize, item.max_chars)
    return flow.pages


def _pages(inputs: ReportInputs) -> list[Page]:
    return [p for section in report_sections(inputs) for p in section.pages]


def _contents(inputs: ReportInputs, pages: list[Page]) -> list[str]:
    """``"page n: title"`` of each of ``pages``, ``n`` its first page in the PDF (the
    pages laid out once without their figures to count them)."""
    lines = [f"page {i}: {p.title}" for i, p in enumerate(pages, start=1)]
    counts = [len(_title_pages(inputs, p, lines)) if p.layout == "title"
              else len(page_figures(p, draw=False)) for p in pages]
    starts = [1 + sum(counts[:i]) for i in range(len(pages))]
    return [f"page {n}: {p.title}" for n, p in zip(starts, pages, strict=True)]


def contents(inputs: ReportInputs) -> list[str]:
    """Page list of the PDF, ``"page n: title"`` (matches :func:`report_pages`)."""
    with report_style():
        return _contents(inputs, _pages(inputs))


def page_figures(spec: Page, draw: bool = True) -> list[Figure]:
    """The A4 figures of a ``tables`` or ``figures`` page (more than one when its tables
    continue); ``draw=False``: the figures' panels are not drawn."""
    return _tables_pages(spec) if spec.layout == "tables" else _figures_pages(spec, draw)


def report_pages(inputs: ReportInputs) -> Iterator[Figure]:
    """Yield the report's pages (A4 figures) in order, those of each
    :class:`~pvtool.report.sections.Page` in turn; build and save them inside
    :func:`~pvtool.report.style.report_style`."""
    pages = _pages(inputs)
    lines = _contents(inputs, pages)
    for spec in pages:
        yield from _title_pages(inputs, spec, lines) if spec.layout == "title" \
            else page_figures(spec)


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

"""The report as a PDF (matplotlib ``PdfPages``, A4 portrait):

1. title page: provenance (generated, pvtool versions, model hash) and the summary table;
2. one page per scenario: the five-panel figure and the scenario's table;
3. comparisons: tracking error offside vs constp0 with its table; energy bars with the
   savings table;
4. identification (when given): flow maps with the parameter table; validation, residual
   autocorrelation and fit table; the flow tables of every valve;
5. the input files with their sha256.

Deterministic: ``CreationDate`` is not written, the only date is ``generated``.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from matplotlib import rcParams
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure, SubFigure
from matplotlib.font_manager import FontProperties
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.textpath import TextToPath

from pvtool.report import figures as F
from pvtool.report import tables as T
from pvtool.report.build import ReportInputs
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
MARGIN_BOTTOM = 0.45
_HEADER_BG = "#EEEEEE"
_ZEBRA = "#F5F7FA"
_RULE = "#999999"


def _size_in(container: Figure | SubFigure) -> tuple[float, float]:
    dpi = container.figure.dpi
    return container.bbox.width / dpi, container.bbox.height / dpi


def draw_table(container: Figure | SubFigure, table: T.Table, x0: float, y_top: float,
               width: float, fontsize: float = 7.5, max_chars: int = 48,
               title: bool = True) -> float:
    """Draw ``table`` with its top-left corner at (``x0``, ``y_top``) in inches from the
    container's lower-left corner, at most ``width`` inches wide (the font shrinks to fit,
    down to 5 pt); return the bottom (in)."""
    W, H = _size_in(container)
    tr = container.transSubfigure
    t2p = TextToPath()

    def text_w(s: str, fs: float, bold: bool) -> float:
        if not s:
            return 0.0
        prop = FontProperties(family=rcParams["font.family"], size=fs,
                              weight="bold" if bold else "normal")
        return t2p.get_text_width_height_descent(s, prop, ismath=False)[0] / 72.0

    def text(x, y, s, **kw):
        container.text(x / W, y / H, s, transform=tr, **kw)

    def wrap_w(s: str, w: float, fs: float, bold: bool) -> list[str]:
        lines = [""]
        for word in s.split():
            trial = f"{lines[-1]} {word}".strip()
            if text_w(trial, fs, bold) > w and lines[-1]:
                lines.append(word)
            else:
                lines[-1] = trial
        return lines

    ncol = len(table.columns)
    numeric = table.numeric_columns()
    cells = [[textwrap.wrap(c, max_chars) or [""] for c in r] for r in table.rows]
    pad = 0.05
    fs = fontsize
    for _ in range(10):
        heads, nat = [], []
        for j in range(ncol):
            body_w = max([text_w(ln, fs, j == 0) for r in cells for ln in r[j]] + [0.15])
            words = table.columns[j].split()
            chars = max(12, max((len(w) for w in words), default=1))
            head = textwrap.wrap(table.columns[j], chars) or [""]
            # widen the header lines up to the body width when that saves lines
            while len(head) > 1:
                joined = textwrap.wrap(table.columns[j], chars + 4)
                if max(text_w(h, fs, True) for h in joined) > max(
                        body_w, max(text_w(h, fs, True) for h in head)):
                    break
                head, chars = joined, chars + 4
            heads.append(head)
            nat.append(max(body_w, max(text_w(h, fs, True) for h in head)) + 2 * pad)
        if sum(nat) <= width or fs <= 5.0:
            break
        fs = max(5.0, fs * width / sum(nat) * 0.98)
    extra = max(width - sum(nat), 0.0) / ncol
    widths = [w + extra for w in nat]
    total = sum(widths)
    heads = [wrap_w(table.columns[j], widths[j] - 2 * pad, fs, True) for j in range(ncol)]
    line_h = 1.3 * fs / 72.0
    y = y_top
    if title:
        text(x0, y, table.title, fontsize=fs + 1.5, fontweight="bold", va="top")
        y -= 1.6 * line_h

    def rule(yy, lw=0.6, color=_RULE):
        container.add_artist(Line2D([x0 / W, (x0 + total) / W], [yy / H, yy / H],
                                    transform=tr, lw=lw, color=color))

    def band(yy, hh, color):
        container.add_artist(Rectangle((x0 / W, (yy - hh) / H), total / W, hh / H,
                                       transform=tr, facecolor=color, edgecolor="none"))

    hh = max(len(h) for h in heads) * line_h + 0.06
    band(y, hh, _HEADER_BG)
    x = x0
    for j in range(ncol):
        tx, ha = (x + widths[j] - pad, "right") if numeric[j] else (x + pad, "left")
        text(tx, y - 0.03, "\n".join(heads[j]), fontsize=fs, fontweight="bold", va="top",
             ha=ha, ma=ha, linespacing=1.15)
        x += widths[j]
    y -= hh
    rule(y, 0.9, "#666666")
    for i, r in enumerate(cells):
        rh = max(len(c) for c in r) * line_h + 0.04
        if i % 2 == 1:
            band(y, rh, _ZEBRA)
        x = x0
        for j in range(ncol):
            tx, ha = (x + widths[j] - pad, "right") if numeric[j] else (x + pad, "left")
            text(tx, y - 0.02, "\n".join(r[j]), fontsize=fs, va="top", ha=ha, ma=ha,
                 fontweight="bold" if j == 0 else "normal", linespacing=1.15)
            x += widths[j]
        y -= rh
    rule(y, 0.9, "#666666")
    if table.note:
        y -= 0.05
        nfs = fs - 0.5
        lines = wrap_w(table.note, width, nfs, False)
        text(x0, y, "\n".join(lines), fontsize=nfs, va="top", color="#444444",
             style="italic", linespacing=1.2)
        y -= len(lines) * 1.2 * nfs / 72.0 + 0.02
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


def _title_page(inputs: ReportInputs, contents: list[str]) -> Figure:
    m = inputs.matrix
    page, _ = _page()
    W, H = A4_PAGE_IN
    x, y, w = MARGIN_X, H - MARGIN_TOP - 0.2, W - 2 * MARGIN_X
    page.text(x / W, y / H, "Programmable-valve boom: simulation report", fontsize=16,
              fontweight="bold", va="top")
    y -= 0.45
    meta = T.provenance_rows(inputs)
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
    y = draw_table(page, T.summary_table(m), x, y, w, fontsize=7.5) - 0.25
    y = draw_table(page, T.savings_table(m), x, y, w, fontsize=7.5) - 0.25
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


def _figure_page(build, table_list: list[T.Table], fig_height: float) -> Figure:
    page, sub = _page(fig_height)
    build(sub)
    W, H = A4_PAGE_IN
    y = H - MARGIN_TOP - fig_height - 0.15
    for tab in table_list:
        y = draw_table(page, tab, MARGIN_X, y, W - 2 * MARGIN_X) - 0.2
    return page


def contents(inputs: ReportInputs) -> list[str]:
    """Page list of the PDF, ``"page n: title"`` (matches :func:`report_pages`)."""
    m, ident = inputs.matrix, inputs.ident
    titles = ["Summary"] + [sc.title for sc in m.scenarios]
    titles += ["Tracking error after mode changes", "Supply energy and savings"]
    if ident is not None:
        titles.append("Identification: flow maps and parameters")
        if (ident.validation is not None or ident.residual_autocorr is not None
                or T.ident_fit_table(ident) is not None):
            titles.append("Identification: validation and model fit")
        titles.append("Identification: flow tables")
    titles.append("Input files and their sha256")
    return [f"page {i}: {t}" for i, t in enumerate(titles, start=1)]


def report_pages(inputs: ReportInputs):
    """Yield the report's pages (A4 Figures) in order; build and save them inside
    :func:`~pvtool.report.style.report_style`."""
    m, ident = inputs.matrix, inputs.ident
    yield _title_page(inputs, contents(inputs))
    for sc in m.scenarios:
        yield _figure_page(lambda p, sc=sc: F.scenario_figure(sc, fig=p),
                           [T.scenario_table(sc)], 7.45)
    yield _figure_page(lambda p: F.tracking_comparison_figure(m, fig=p),
                       [T.comparison_table(m)], 1.0 + 1.7 * len(m.scenarios))
    yield _figure_page(lambda p: F.energy_bars_figure(m, fig=p), [T.savings_table(m)], 5.6)
    if ident is None:
        yield _inputs_page(inputs)
        return
    yield _figure_page(lambda p: F.flow_map_figure(ident, fig=p),
                       [T.ident_parameter_table(ident)], 7.3)
    fit = T.ident_fit_table(ident)
    if ident.validation is not None or ident.residual_autocorr is not None or fit:
        yield _ident_fit_page(inputs, fit)
    yield _knots_page(inputs)
    yield _inputs_page(inputs)


def _ident_fit_page(inputs: ReportInputs, fit: T.Table | None) -> Figure:
    ident = inputs.ident
    assert ident is not None
    parts = []
    if ident.validation is not None:
        parts.append((4.4, F.validation_figure))
    if ident.residual_autocorr is not None:
        parts.append((2.5, F.autocorr_figure))
    height = sum(h for h, _ in parts) if parts else 0.0
    page, sub = _page(height if parts else None)
    if sub is not None:
        subs = sub.subfigures(len(parts), 1, height_ratios=[h for h, _ in parts],
                              squeeze=False)[:, 0]
        for sub, (_, fn) in zip(subs, parts, strict=True):
            fn(ident, fig=sub)
    W, H = A4_PAGE_IN
    y = H - MARGIN_TOP - height - 0.15
    if fit is not None:
        y = draw_table(page, fit, MARGIN_X, y, W - 2 * MARGIN_X, max_chars=80)
    # The identification's wall times are not shown: they differ from run to run, and
    # the same inputs must give the same report bytes (they stay in summary.json).
    return page


def _knots_page(inputs: ReportInputs) -> Figure:
    ident = inputs.ident
    assert ident is not None
    page, _ = _page()
    W, H = A4_PAGE_IN
    gap = 0.25
    col_w = (W - 2 * MARGIN_X - gap) / 2
    page.text(MARGIN_X / W, (H - MARGIN_TOP) / H, "Identified flow tables", fontsize=11,
              fontweight="bold", va="top")
    y_col = [H - MARGIN_TOP - 0.4] * 2
    for k, v in enumerate(ident.valves):
        j = k % 2
        tab = T.ident_knot_table(v)
        tab = T.Table(key=tab.key, title=tab.title,
                      columns=("opening (V)", "K (L/min at 1 MPa)", "SE", "nominal",
                               "samples"), rows=tab.rows)
        y_col[j] = draw_table(page, tab, MARGIN_X + j * (col_w + gap), y_col[j], col_w,
                              fontsize=7.0, max_chars=30) - 0.25
    y = min(y_col)
    if ident.inputs:
        tab = T.Table(key="ident-inputs", title="Logs used by the identification",
                      columns=("role", "file", "sha256"),
                      rows=tuple((str(i["role"]), str(i["path"]), str(i["sha256"]))
                                 for i in ident.inputs))
        draw_table(page, tab, MARGIN_X, y, W - 2 * MARGIN_X, fontsize=6.5, max_chars=64)
    return page


def _inputs_page(inputs: ReportInputs) -> Figure:
    page, _ = _page()
    W, H = A4_PAGE_IN
    y = H - MARGIN_TOP
    page.text(MARGIN_X / W, y / H, "Inputs", fontsize=11, fontweight="bold", va="top")
    page.text(MARGIN_X / W, (y - 0.3) / H, "Every number in this report is computed from "
              "these files when the report is made.", fontsize=8, va="top")
    tab = T.Table(key="inputs", title="Input files", columns=("role", "file", "sha256"),
                  rows=tuple(inputs.input_files()))
    draw_table(page, tab, MARGIN_X, y - 0.6, W - 2 * MARGIN_X, fontsize=6.5, max_chars=64)
    return page


def write_pdf(inputs: ReportInputs, path: Path) -> int:
    """Write the PDF report to ``path``; return the number of pages."""
    n = 0
    with report_style():
        meta = {"Title": "Programmable-valve boom: simulation report",
                "Creator": f"pvtool {inputs.report_version}", "CreationDate": None}
        with PdfPages(path, metadata=meta) as pdf:
            for page in report_pages(inputs):
                n += 1
                _footer(page, inputs, n)
                freeze_layout(page)
                pdf.savefig(page)
    return n

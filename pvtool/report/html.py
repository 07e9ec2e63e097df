"""The report as one self-contained HTML file: figures inline as SVG (text as paths, so
no fonts are needed), styles inline, no scripts and no network access; readable on a
phone (fluid layout, tables scroll sideways) and printable (A4, figures kept whole).

The output is deterministic: matplotlib's SVG ids are salted with a fixed string and
prefixed per figure, the SVG date is dropped, and the only date is ``generated``.
"""

from __future__ import annotations

import io
import re
from html import escape

from matplotlib.figure import Figure

from pvtool.report import tables as T
from pvtool.report.build import ReportInputs
from pvtool.report.provenance import provenance_rows
from pvtool.report.sections import (
    REPORT_TITLE,
    FigureItem,
    Heading,
    Section,
    report_sections,
)
from pvtool.report.style import CONTROLLER_COLORS, controller_label, freeze_layout, report_style

CSS = """
:root { --fg: #1a1a1a; --muted: #555; --line: #d0d0d0; --zebra: #f5f7fa; }
* { box-sizing: border-box; }
html { -webkit-text-size-adjust: 100%; text-size-adjust: 100%; }
body { margin: 0; color: var(--fg); background: #fff;
  font: 16px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; }
main { max-width: 62rem; margin: 0 auto; padding: 1rem; }
h1 { font-size: 1.6rem; margin: 0.5rem 0; line-height: 1.2; }
h2 { font-size: 1.3rem; margin: 2rem 0 0.6rem; padding-top: 0.4rem;
  border-top: 2px solid var(--line); }
h3 { font-size: 1.05rem; margin: 1.2rem 0 0.4rem; }
p { margin: 0.4rem 0; }
.meta { color: var(--muted); font-size: 0.9rem; }
.meta dt { font-weight: 600; float: left; clear: left; margin-right: 0.4rem; }
.meta dd { margin: 0 0 0.15rem 0; overflow-wrap: anywhere; }
nav ul { padding-left: 1.2rem; margin: 0.3rem 0; columns: 2 14rem; }
figure { margin: 1rem 0; break-inside: avoid; page-break-inside: avoid; }
.fig-wrap { overflow-x: auto; -webkit-overflow-scrolling: touch; }
figure svg { display: block; width: 100%; min-width: 30rem; height: auto; }
figcaption { font-size: 0.9rem; color: var(--muted); margin-top: 0.3rem; }
.table-wrap { overflow-x: auto; -webkit-overflow-scrolling: touch; margin: 0.6rem 0 1rem; }
table { border-collapse: collapse; font-size: 0.88rem; min-width: 100%; }
caption { text-align: left; font-weight: 600; padding: 0.2rem 0; }
th, td { border-bottom: 1px solid var(--line); padding: 0.25rem 0.5rem; vertical-align: top; }
thead th { border-bottom: 2px solid #999; text-align: left; background: #fafafa; }
thead th.num { text-align: right; }
tbody th { text-align: left; font-weight: 600; }
tbody tr:nth-child(even) { background: var(--zebra); }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.note { font-size: 0.85rem; color: var(--muted); }
.notice { border-left: 4px solid #E69F00; padding: 0.3rem 0.6rem; background: #fff8e6; }
code, .hash { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 0.85em; }
.hash { overflow-wrap: anywhere; word-break: break-all; }
th.short { white-space: nowrap; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; vertical-align: -0.1em;
  border-radius: 2px; margin-right: 0.3em; }
@media (max-width: 40rem) {
  body { font-size: 15px; } main { padding: 0.6rem; }
  h1 { font-size: 1.3rem; } h2 { font-size: 1.15rem; }
  table { font-size: 0.8rem; } th, td { padding: 0.2rem 0.35rem; }
}
@page { size: A4; margin: 14mm 12mm; }
@media print {
  body { font-size: 10pt; } main { max-width: none; padding: 0; }
  nav { display: none; }
  h2 { break-before: page; page-break-before: always; border-top: none; }
  h2.first { break-before: auto; page-break-before: auto; }
  .table-wrap, .fig-wrap { overflow: visible; }
  figure svg { min-width: 0; }
  table, figure { break-inside: avoid; page-break-inside: avoid; }
  tbody tr:nth-child(even) { background: #f2f2f2; -webkit-print-color-adjust: exact;
    print-color-adjust: exact; }
}
"""


def figure_svg(fig: Figure, prefix: str, title: str) -> str:
    """``fig`` as an inline ``<svg>`` element: no XML prolog, ids prefixed with
    ``prefix`` (several SVGs share one document), fluid width, an accessible title."""
    freeze_layout(fig)
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    svg = buf.getvalue()
    svg = svg[svg.index("<svg"):]
    svg = re.sub(r"\s*<metadata>.*?</metadata>", "", svg, flags=re.S)
    svg = re.sub(r'\bid="([^"]+)"', rf'id="{prefix}-\1"', svg)
    svg = re.sub(r'href="#([^"]+)"', rf'href="#{prefix}-\1"', svg)
    svg = re.sub(r"url\(#([^)]+)\)", rf"url(#{prefix}-\1)", svg)
    head_end = svg.index(">")
    head = svg[:head_end]
    head = re.sub(r'\s(width|height)="[^"]*"', "", head)
    head += f' role="img" aria-label="{escape(title)}"'
    return head + svg[head_end:].rstrip() + "\n"


_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_HASH_CLASS = ' class="hash"'


def _cell_class(text: str, numeric: bool) -> str:
    if _SHA256.match(text):
        return _HASH_CLASS
    return ' class="num"' if numeric else ""


def table_html(table: T.Table) -> str:
    """A :class:`~pvtool.report.tables.Table` as an HTML table (``id="table-<key>"``)."""
    out = [f'<div class="table-wrap"><table id="table-{escape(table.key)}">',
           f"<caption>{escape(table.title)}</caption>", "<thead><tr>"]
    numeric = table.numeric_columns()
    out += [f'<th scope="col"{_cell_class("", n)}>{escape(c)}</th>'
            for c, n in zip(table.columns, numeric, strict=True)]
    out.append("</tr></thead><tbody>")
    for row in table.rows:
        short = ' class="short"' if len(row[0]) <= 20 else ""
        cells = [f'<th scope="row"{short}>{escape(row[0])}</th>']
        cells += [f"<td{_cell_class(c, n)}>{escape(c)}</td>"
                  for c, n in zip(row[1:], numeric[1:], strict=True)]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table></div>")
    if table.note:
        out.append(f'<p class="note">{escape(table.note)}</p>')
    return "\n".join(out)


class Doc:
    """Collects the body of the document and numbers the figures."""

    def __init__(self) -> None:
        self.parts: list[str] = []
        self.n_fig = 0

    def add(self, html: str) -> None:
        self.parts.append(html)

    def figure(self, fig: Figure, caption: str, fig_id: str) -> None:
        self.n_fig += 1
        svg = figure_svg(fig, f"f{self.n_fig}", caption)
        self.parts.append(f'<figure id="fig-{escape(fig_id)}">\n<div class="fig-wrap">{svg}'
                          f"</div><figcaption>Figure {self.n_fig}. {escape(caption)}"
                          "</figcaption></figure>")


def render_html(inputs: ReportInputs) -> str:
    """The whole report as an HTML document (a string)."""
    with report_style():
        return _render(inputs)


def swatches(controllers) -> str:
    """Each controller's colour swatch, label and name, as inline HTML."""
    return " ".join(
        f'<span class="swatch" style="background:{CONTROLLER_COLORS[c]}"></span>'
        f"{escape(controller_label(c))} (<code>{escape(c)}</code>)"
        for c in controllers if c in CONTROLLER_COLORS)


def _header(doc: Doc, inputs: ReportInputs) -> None:
    """Title, provenance, the controllers' colours and the notices."""
    doc.add(f"<header><h1>{escape(REPORT_TITLE)}</h1>")
    meta = provenance_rows(inputs)
    doc.add('<dl class="meta">' + "".join(
        f"<dt>{escape(k)}:</dt><dd{_HASH_CLASS if 'sha256' in k else ''}>{escape(v)}</dd>"
        for k, v in meta) + "</dl>")
    doc.add('<p class="meta">Controllers and their colours in all figures: '
            f"{swatches(inputs.matrix.controllers)}.</p>")
    doc.add("</header>")
    for n in inputs.notices:
        doc.add(f'<p class="notice">{escape(n)}</p>')


def _section(doc: Doc, section: Section, first: bool) -> None:
    """One ``<section>``: its heading, then the items of its pages in order."""
    h2 = ' class="first"' if first else ""
    doc.add(f'<section id="{escape(section.key)}"><h2{h2}>{escape(section.title)}</h2>')
    for page in section.pages:
        if page.intro:
            doc.add(f"<p>{escape(page.intro)}</p>")
        for item in page.items:
            if isinstance(item, FigureItem):
                doc.figure(item.draw(), item.caption, item.key)
            elif isinstance(item, Heading):
                doc.add(f"<h3>{escape(item.text)}</h3>")
            elif item.in_html:
                doc.add(table_html(item.table))
    doc.add("</section>")


def _render(inputs: ReportInputs) -> str:
    doc = Doc()
    _header(doc, inputs)
    return html_document(doc, report_sections(inputs), REPORT_TITLE, inputs.report_version)


def html_document(doc: Doc, sections: list[Section], title: str, version: str) -> str:
    """The HTML document: the header already in ``doc``, then the contents and
    ``sections``; call inside :func:`~pvtool.report.style.report_style`."""
    doc.add("<nav><strong>Contents</strong><ul>" + "".join(
        f'<li><a href="#{s.key}">{escape(s.title)}</a></li>' for s in sections)
        + "</ul></nav>")
    for i, section in enumerate(sections):
        _section(doc, section, first=i == 0)
    body = "\n".join(doc.parts)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f'<meta name="generator" content="pvtool {escape(version)}">\n'
            f"<title>{escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n"
            f"{body}\n</main>\n</body>\n</html>\n")

"""The sweep report as HTML and PDF, laid out by the report's own machinery
(:mod:`pvtool.report.html`, :mod:`pvtool.report.pdf`) from the sections of
:mod:`pvtool.report.sweep_pages`. Deterministic like the run-matrix report: the only
date is ``generated``."""

from __future__ import annotations

from html import escape
from pathlib import Path

from matplotlib.backends.backend_pdf import PdfPages

from pvtool.report import html as H
from pvtool.report import pdf as P
from pvtool.report.style import CONTROLLER_COLORS, controller_label, freeze_layout, report_style
from pvtool.report.sweep_pages import SWEEP_TITLE, SweepInputs, sweep_sections


def render_sweep_html(inputs: SweepInputs) -> str:
    """The whole sweep report as an HTML document (a string)."""
    with report_style():
        doc = H._Doc()
        doc.add(f"<header><h1>{escape(SWEEP_TITLE)}</h1>")
        doc.add(f'<p class="meta">pvtool {escape(inputs.report_version)}, generated '
                f"{escape(inputs.generated)}; sweep folder {escape(str(inputs.folder))}</p>")
        ctrls = dict.fromkeys(inputs.table.frame["controller"])
        swatches = " ".join(
            f'<span class="swatch" style="background:{CONTROLLER_COLORS[c]}"></span>'
            f"{escape(controller_label(c))} (<code>{escape(c)}</code>)"
            for c in ctrls if c in CONTROLLER_COLORS)
        doc.add(f'<p class="meta">Controllers and their colours: {swatches}.</p></header>')
        for n in inputs.notices:
            doc.add(f'<p class="notice">{escape(n)}</p>')
        sections = sweep_sections(inputs)
        doc.add("<nav><strong>Contents</strong><ul>" + "".join(
            f'<li><a href="#{s.key}">{escape(s.title)}</a></li>' for s in sections)
            + "</ul></nav>")
        for i, section in enumerate(sections):
            H._section(doc, section, first=i == 0)
    body = "\n".join(doc.parts)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f'<meta name="generator" content="pvtool {escape(inputs.report_version)}">\n'
            f"<title>{escape(SWEEP_TITLE)}</title>\n<style>{H.CSS}</style>\n</head>\n"
            f"<body>\n<main>\n{body}\n</main>\n</body>\n</html>\n")


def write_sweep_pdf(inputs: SweepInputs, path: Path) -> int:
    """Write the sweep report as a PDF (A4 pages) to ``path``; the number of pages."""
    n = 0
    with report_style():
        meta = {"Title": SWEEP_TITLE, "Creator": f"pvtool {inputs.report_version}",
                "CreationDate": None}
        with PdfPages(path, metadata=meta) as pdf:
            for section in sweep_sections(inputs):
                for spec in section.pages:
                    page = P._tables_page(spec) if spec.layout == "tables" \
                        else P._figures_page(spec)
                    n += 1
                    P._footer(page, inputs, n)
                    freeze_layout(page)
                    pdf.savefig(page)
    return n

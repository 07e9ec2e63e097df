"""The sweep report as HTML and PDF, laid out by the report's own machinery
(:mod:`pvtool.report.html`, :mod:`pvtool.report.pdf`) from the sections of
:mod:`pvtool.report.sweep_pages`. Deterministic like the run-matrix report: the only
date is ``generated``."""

from __future__ import annotations

from html import escape
from pathlib import Path

from pvtool.report.html import Doc, html_document, swatches
from pvtool.report.pdf import page_figures, save_pages
from pvtool.report.style import report_style
from pvtool.report.sweep_pages import SWEEP_TITLE, SweepInputs, sweep_sections


def render_sweep_html(inputs: SweepInputs) -> str:
    """The whole sweep report as an HTML document (a string)."""
    with report_style():
        doc = Doc()
        doc.add(f"<header><h1>{escape(SWEEP_TITLE)}</h1>")
        doc.add(f'<p class="meta">pvtool {escape(inputs.report_version)}, generated '
                f"{escape(inputs.generated)}; sweep folder {escape(str(inputs.folder))}</p>")
        ctrls = dict.fromkeys(inputs.table.frame["controller"])
        doc.add(f'<p class="meta">Controllers and their colours: {swatches(ctrls)}.</p>'
                "</header>")
        for n in inputs.notices:
            doc.add(f'<p class="notice">{escape(n)}</p>')
        return html_document(doc, sweep_sections(inputs), SWEEP_TITLE, inputs.report_version)


def write_sweep_pdf(inputs: SweepInputs, path: Path) -> int:
    """Write the sweep report as a PDF (A4 pages) to ``path``; the number of pages."""
    with report_style():
        pages = (page for section in sweep_sections(inputs) for spec in section.pages
                 for page in page_figures(spec))
        return save_pages(pages, path, SWEEP_TITLE, inputs)

"""The PDF report: page count and order, A4, page 1 rendered to PNG with pdftoppm, the
text of the title page, determinism, and pages that fit: every word of the report (tables,
figures) inside its page's text area and none drawn on another (:mod:`pdfwords`)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from matplotlib import image as mpimg
from pdfwords import Word, page_problems, pdf_problems

from pvtool.commands.report import ReportOptions, run_report
from pvtool.report.build import load_inputs
from pvtool.report.pdf import contents, page_figures, save_pages, write_pdf
from pvtool.report.sections import Page, TableItem
from pvtool.report.style import report_style
from pvtool.report.tables import Table

N_SCENARIOS = 5  # the paper's four on the constant supply, slow 25 kg on the LS pump
N_SMALL = 2  # small_matrix_dir: slow 25 kg on each supply
needs_poppler = pytest.mark.skipif(
    shutil.which("pdftoppm") is None or shutil.which("pdftotext") is None,
    reason="pdftoppm/pdftotext not installed (Debian package 'poppler-utils'); .ci/run "
           "installs it")


def _pages(pdf: Path) -> int:
    data = pdf.read_bytes()
    counts = [int(c) for c in re.findall(rb"/Type /Pages[^>]*?/Count (\d+)", data)]
    assert len(counts) == 1
    assert len(re.findall(rb"/Type /Page\b(?!s)", data)) == counts[0]
    return counts[0]


def _contents_of(pdf: Path) -> list[tuple[int, str]]:
    text = subprocess.run(["pdftotext", "-layout", "-f", "1", "-l", "3", str(pdf), "-"],
                          capture_output=True, text=True, timeout=60).stdout
    return [(int(n), t.strip()) for n, t in re.findall(r"^\s+page (\d+): (.+)$", text, re.M)]


@needs_poppler
def test_page_count_and_a4(built_report):
    pdf = built_report["pdf"]
    # title + two per scenario (figures, energy) + 2 comparisons + 5 identification (flow
    # maps, flow surfaces, validation, cross-validation, tables) + inputs, each listed in
    # the contents at its first page; the pages between are continued tables
    entries = _contents_of(pdf)
    assert len(entries) == 1 + 2 * N_SCENARIOS + 2 + 5 + 1
    starts = [n for n, _ in entries]
    assert starts[0] == 1 and starts == sorted(set(starts))
    n = _pages(pdf)
    assert n >= starts[-1]
    pages = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True,
                           timeout=60).stdout.split("\f")
    for k in set(range(1, n + 1)) - set(starts):
        assert "(continued)" in pages[k - 1], k
    boxes = set(re.findall(rb"/MediaBox \[ ([^\]]+) \]", pdf.read_bytes()))
    assert len(boxes) == 1
    w, h = (float(v) for v in boxes.pop().split()[2:])
    assert abs(w - 595.3) < 1 and abs(h - 841.9) < 1  # A4 in points


def test_without_identification(small_matrix_dir, tmp_path):
    inputs = load_inputs(small_matrix_dir, None, "2024-01-02", "test")
    pdf = tmp_path / "r.pdf"
    n = write_pdf(inputs, pdf)
    lines = contents(inputs)
    assert len(lines) == 1 + 2 * N_SMALL + 2 + 1
    assert n == _pages(pdf) >= int(lines[-1].split()[1].rstrip(":"))


def test_deterministic(small_matrix_dir, ident_summary, small_report, tmp_path):
    again = tmp_path / "again.pdf"
    run_report(ReportOptions(small_matrix_dir, (again,), ident_summary, "2024-01-02", False))
    assert again.read_bytes() == small_report["pdf"].read_bytes()
    assert b"CreationDate" not in again.read_bytes()


@needs_poppler
def test_first_page_png_and_text(built_report, tmp_path):
    pdf = built_report["pdf"]
    r = subprocess.run(["pdftoppm", "-png", "-r", "60", "-f", "1", "-l", "1", str(pdf),
                        str(tmp_path / "page")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    png = next(tmp_path.glob("page*.png"))
    img = mpimg.imread(png)[..., :3]
    assert img.shape[0] == pytest.approx(img.shape[1] * 841.9 / 595.3, abs=2)
    ink = (img.min(axis=2) < 0.9).mean()
    assert 0.01 < ink < 0.5, ink

    text = subprocess.run(["pdftotext", "-layout", "-f", "1", "-l", "1", str(pdf), "-"],
                          capture_output=True, text=True, timeout=60).stdout
    assert "simulation report" in text and "generated:" in text and "2024-01-02" in text
    assert "Summary" in text and "saving vs" in text
    for c in ("off-side ARC", "constant-P0 ARC", "conventional valve"):
        assert c in text
    rows = [ln for ln in text.splitlines() if ln.strip().startswith(("slow, ", "fast, "))]
    assert len(rows) >= 3 * N_SCENARIOS  # summary table (and savings table) rows
    n = dict((t, k) for k, t in _contents_of(pdf))["Fast trajectory, 25 kg payload"]
    scen = subprocess.run(["pdftotext", "-f", str(n), "-l", str(n), str(pdf), "-"],
                          capture_output=True, text=True, timeout=60).stdout
    assert "Fast trajectory, 25 kg payload" in scen and "working mode" in scen
    assert "time (s)" in scen and "figures of merit" in scen


@needs_poppler
def test_figure_only_pages_have_their_captions(small_report):
    """A page of figures without tables carries the figures' captions, as the HTML
    report does (the flow surfaces' page: what is drawn and where the CSV comes from)."""
    text = subprocess.run(["pdftotext", "-layout", str(small_report["pdf"]), "-"],
                          capture_output=True, text=True, timeout=60).stdout
    pages = text.split("\f")
    surface = [p for p in pages if "Valve flow surfaces" in p]
    assert len(surface) == 1
    flat = " ".join(surface[0].split())
    assert "Steady-state flow Q" in flat and "export --format flowmap" in flat


@needs_poppler
def test_every_word_fits_its_page(built_report):
    """No word past a margin, under the footer or on another word (tick labels too)."""
    problems = pdf_problems(built_report["pdf"])
    assert not problems, {n: p[:5] for n, p in problems.items()}


def test_word_box_check_flags_what_does_not_fit():
    size = (595.3, 841.9)
    footer = [Word(1, t, x, 826, x + 20, 834) for t, x in
              (("pvtool", 36), ("0.1", 60), ("report,", 80), ("generated", 110),
               ("2024-01-02", 150), ("page", 530), ("3", 552))]
    ok = [Word(1, "a", 40, 100, 60, 108), Word(1, "b", 62, 100, 80, 108)]
    assert page_problems(ok + footer, size) == []
    wide = Word(1, "wide", 550, 200, 580, 208)
    on = Word(1, "on", 45, 102, 70, 110)
    low = Word(1, "low", 100, 820, 120, 829)
    found = " ".join(page_problems([*ok, wide, on, low, *footer], size))
    assert "past a margin: 'wide'" in found and "'a' and 'on'" in found
    assert "under the footer line" in found


@needs_poppler
def test_long_and_wide_tables_continue(tmp_path):
    """A table longer than a page continues on the next with its header repeated; one
    too wide at the smallest font is split by columns, the first repeated."""
    long = Table("long", "A long table", ("row", "value (unit)"),
                 tuple((f"row {i}", f"{i}.5") for i in range(150)))
    wide = Table("wide", "A wide table", ("row", *(f"measure number {j}" for j in range(30))),
                 tuple((f"case {i}", *(f"{i * j}.25" for j in range(30))) for i in range(4)))
    with report_style():
        figs = [*page_figures(Page("long", (TableItem(long),), layout="tables",
                                   heading="Long")),
                *page_figures(Page("wide", (TableItem(wide),), layout="tables",
                                   heading="Wide"))]
        pdf = tmp_path / "t.pdf"
        n = save_pages(figs, pdf, "t", type("I", (), {"report_version": "0.1",
                                                       "generated": "2024-01-02"})())
    assert n >= 3
    assert pdf_problems(pdf) == {}
    pages = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True,
                           timeout=60).stdout.split("\f")
    assert "A long table (continued)" in pages[1] and "value (unit)" in pages[1]
    assert "row 149" in pages[n - 2]
    wide_text = pages[n - 1]
    assert "A wide table (continued)" in wide_text and wide_text.count("case 3") >= 2

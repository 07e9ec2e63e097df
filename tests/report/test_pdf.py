"""The PDF report: page count and order, A4, page 1 rendered to PNG with pdftoppm, the
text of the title page, determinism."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from matplotlib import image as mpimg

from pvtool.commands.report import ReportOptions, run_report
from pvtool.report.build import load_inputs
from pvtool.report.pdf import contents, write_pdf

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


def test_page_count_and_a4(built_report):
    pdf = built_report["pdf"]
    # title + two per scenario (figures, energy) + 2 comparisons + 5 identification (flow
    # maps, flow surfaces, validation, cross-validation, tables) + inputs
    assert _pages(pdf) == 1 + 2 * N_SCENARIOS + 2 + 5 + 1
    boxes = set(re.findall(rb"/MediaBox \[ ([^\]]+) \]", pdf.read_bytes()))
    assert len(boxes) == 1
    w, h = (float(v) for v in boxes.pop().split()[2:])
    assert abs(w - 595.3) < 1 and abs(h - 841.9) < 1  # A4 in points


def test_without_identification(small_matrix_dir, tmp_path):
    inputs = load_inputs(small_matrix_dir, None, "2024-01-02", "test")
    pdf = tmp_path / "r.pdf"
    n = write_pdf(inputs, pdf)
    assert n == _pages(pdf) == 1 + 2 * N_SMALL + 2 + 1 == len(contents(inputs))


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
    scen = subprocess.run(["pdftotext", "-f", "8", "-l", "8", str(pdf), "-"],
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

"""The HTML report: one self-contained file (no network, no scripts), the provenance
shown, deterministic, and it really renders in headless Chromium (desktop and phone
widths, and printed to PDF)."""

from __future__ import annotations

import datetime
import hashlib
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg

from pvtool import __version__
from pvtool.commands.report import ReportOptions, run_report

CHROMIUM = "/usr/bin/chromium"
SCENARIO_TITLES = ("Slow trajectory, no payload", "Slow trajectory, 25 kg payload",
                   "Fast trajectory, no payload", "Fast trajectory, 25 kg payload",
                   "Slow trajectory, 25 kg payload, load-sensing pump")
#: 5 scenarios (the paper's 4 on the constant supply, slow 25 kg on the LS pump) with a
#: figure and an energy-flow figure each, 2 comparisons, 4 identification figures (flow
#: maps, flow surfaces, validation, residual autocorrelation).
N_FIGURES = 5 * 2 + 2 + 4
#: small_matrix_dir: 2 scenarios (slow 25 kg on each supply).
N_SMALL_FIGURES = 2 * 2 + 2 + 4
needs_chromium = pytest.mark.skipif(
    not Path(CHROMIUM).exists(),
    reason=f"{CHROMIUM} not installed (Debian package 'chromium'); .ci/run installs it")


@pytest.fixture(scope="module")
def html(built_report) -> str:
    return built_report["html"].read_text(encoding="utf-8")


def test_self_contained(html):
    assert html.startswith("<!DOCTYPE html>")
    for bad in ("<script", "<link", "<iframe", "<img", " src=", "@import", "<object"):
        assert bad not in html, bad
    assert not re.search(r"url\((?!#)", html)  # only references into the document
    for m in re.finditer(r"https?://", html):
        before = html[max(0, m.start() - 20):m.start()]
        assert re.search(r'xmlns(:\w+)?="$', before), html[m.start() - 40:m.start() + 40]
    assert '<meta name="viewport"' in html and "@media (max-width" in html
    assert "@media print" in html and "@page" in html


def test_structure_and_unique_ids(html):
    assert html.count("<svg") == N_FIGURES and html.count("<figure") == N_FIGURES
    for title in (*SCENARIO_TITLES, "Summary", "Comparisons", "Identification", "Inputs"):
        assert f">{title}</h2>" in html, title
    ids = re.findall(r'\bid="([^"]+)"', html)
    assert len(ids) == len(set(ids))
    refs = set(re.findall(r'(?:href="#|url\(#)([^")]+)', html))
    assert refs <= set(ids)


def test_provenance_shown(html, matrix_dir):
    assert f"pvtool {__version__}" in html
    rig = Path(__file__).resolve().parents[2] / "data" / "rig.toml"
    assert hashlib.sha256(rig.read_bytes()).hexdigest() in html
    assert hashlib.sha256((matrix_dir / "metrics.json").read_bytes()).hexdigest() in html
    assert "2024-01-02" in html  # the pinned "generated" field ...
    dates = set(re.findall(r"\b20\d\d-\d\d-\d\d\b", html))
    assert dates == {"2024-01-02"}  # ... and no other date


def test_deterministic_and_generated_default(small_matrix_dir, ident_summary, small_report,
                                             tmp_path):
    again = tmp_path / "again.html"
    run_report(ReportOptions(small_matrix_dir, (again,), ident_summary, "2024-01-02", False))
    assert again.read_bytes() == small_report["html"].read_bytes()
    today = tmp_path / "today.html"
    before = datetime.date.today().isoformat()
    run_report(ReportOptions(small_matrix_dir, (today,), None, None, False))
    text = today.read_text(encoding="utf-8")
    assert before in text or datetime.date.today().isoformat() in text
    assert text.count("<svg") == N_SMALL_FIGURES - 4  # no identification section
    assert ">Identification</h2>" not in text


def _chromium(url: str, user_dir: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={user_dir}", "--enable-logging=stderr",
           "--v=0", *args, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


def _not_blank(png: Path, width: int) -> np.ndarray:
    img = mpimg.imread(png)[..., :3]
    assert img.shape[1] == width
    ink = (img.min(axis=2) < 0.9).mean()  # share of pixels that are not (near) white
    assert ink > 0.02, f"screenshot {png} looks blank ({ink:.3%} ink)"
    assert img.std() > 0.05
    return img


@needs_chromium
def test_renders_in_headless_chromium(built_report, tmp_path):
    url = built_report["html"].resolve().as_uri()
    dom = _chromium(url, tmp_path / "u1", "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert "CONSOLE" not in dom.stderr, dom.stderr[-2000:]  # no script or load errors
    out = dom.stdout
    assert out.count("<svg") == N_FIGURES
    assert out.count("<path") > 1000  # the figures' content is in the DOM
    for title in (*SCENARIO_TITLES, "Summary", "Identification", "Inputs"):
        assert title in out
    assert 'id="table-scenario-fast_25kg"' in out

    desk = tmp_path / "desktop.png"
    r = _chromium(url, tmp_path / "u2", f"--screenshot={desk}", "--window-size=1280,2400",
                  "--hide-scrollbars")
    assert r.returncode == 0 and desk.exists(), r.stderr[-2000:]
    img = _not_blank(desk, 1280)
    # a figure is drawn in the first screen: coloured (controller blue) pixels exist
    blue = (np.abs(img - np.array([0x00, 0x72, 0xB2]) / 255).max(axis=2) < 0.08).mean()
    assert blue > 1e-4

    phone = tmp_path / "phone.png"
    r = _chromium(url, tmp_path / "u3", f"--screenshot={phone}", "--window-size=390,2400",
                  "--hide-scrollbars")
    assert r.returncode == 0 and phone.exists(), r.stderr[-2000:]
    _not_blank(phone, 390)


@needs_chromium
def test_prints_to_a4_pages(built_report, tmp_path):
    url = built_report["html"].resolve().as_uri()
    pdf = tmp_path / "printed.pdf"
    r = _chromium(url, tmp_path / "u4", f"--print-to-pdf={pdf}", "--no-pdf-header-footer")
    assert r.returncode == 0 and pdf.exists(), r.stderr[-2000:]
    data = pdf.read_bytes()
    pages = len(re.findall(rb"/Type\s*/Page(?!s)", data))
    # every section starts a page: summary, 4 scenarios, comparisons, identification, inputs
    assert pages >= 8
    if shutil.which("pdfinfo"):
        info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True).stdout
        size = re.search(r"Page size:\s+([\d.]+) x ([\d.]+) pts", info)
        assert size and abs(float(size.group(1)) - 595.3) < 2  # A4 width

"""The report of a sweep folder: the real `pvtool sweep` and `pvtool report` on a tiny
Sobol sweep (20 runs of a 2 s move), HTML and PDF with the sweep pages, deterministic,
rendered by headless Chromium when it is installed."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from sweepcase import RIG, TINY_SPEC, write_spec
from typer.testing import CliRunner

from pvtool.cli import app

CHROMIUM = "/usr/bin/chromium"
runner = CliRunner()

#: The sweep tests' tiny Sobol spec in one chunk per worker task of 10 runs, nothing fixed.
SPEC = TINY_SPEC.replace("chunk = 4", "chunk = 10").replace("Tc = {value = 30.0}\n", "")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The tiny sweep and its report: (sweep folder, html path, pdf path)."""
    d = tmp_path_factory.mktemp("sweep_report")
    write_spec(d, SPEC)
    res = runner.invoke(app, ["-q", "sweep", "--model", str(RIG), "--spec", str(d / "spec.toml"),
                              "--out", str(d / "sw"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["report", str(d / "sw"), "--out", str(d / "r.html"), "--out",
                              str(d / "r.pdf"), "--generated", "2024-01-02"])
    assert res.exit_code == 0, res.output
    return d / "sw", d / "r.html", d / "r.pdf"


def test_html_has_the_sweep_pages(report):
    sw, html, _ = report
    text = html.read_text(encoding="utf-8")
    for key in ("sweep-summary", "sweep-coordination", "sweep-distributions", "sweep-worst",
                "sweep-sensitivity", "inputs"):
        assert f'<section id="{key}">' in text
    # the coordination figures of the one scenario and controller, each worst (median)
    table = text[text.index('id="table-sweep-coordination"'):]
    table = table[:table.index("</table>")]
    assert "meets all (%)" in table and "off-side RMS (kPa; &lt; 50)" in table
    assert "switches (&lt;= 15)" in table and "estimate swings (&lt;= 2)" in table
    # the counts: switches, short modes, estimate swings
    assert len(re.findall(r"<td[^>]*>\d+ \([\d.]+\)</td>", table)) >= 3
    assert 'id="table-sweep-worst-parameters"' in text
    assert text.count("<svg") == 2  # the ECDFs and the Sobol bars
    assert "pvtool simulate --model" in text and "worst/run_" in text
    assert 'id="table-sweep-summary"' in text and "100.0" in text
    assert set(re.findall(r"\b20\d\d-\d\d-\d\d\b", text)) == {"2024-01-02"}
    assert "<script" not in text


def test_deterministic_and_refuses_identify(report, tmp_path):
    sw, html, _ = report
    res = runner.invoke(app, ["report", str(sw), "--out", str(tmp_path / "a.html"),
                              "--generated", "2024-01-02"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "a.html").read_bytes() == html.read_bytes()
    res = runner.invoke(app, ["report", str(sw), "--out", str(tmp_path / "b.html"),
                              "--identify", str(RIG)])
    assert res.exit_code == 2 and "--identify" in res.output


@pytest.mark.skipif(not shutil.which("pdftotext"), reason="poppler-utils not installed")
def test_pdf_pages_and_text(report):
    _, _, pdf = report
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True,
                          text=True, timeout=60).stdout
    # summary, coordination, ECDFs, worst runs, rerun commands, Sobol bars and table, inputs
    assert text.count("\f") == 8
    for needle in ("sweep report", "meeting the paper's 0.01 rad", "Worst runs",
                   "pvtool simulate", "Sobol indices", "first order S1", "max |z1| (mrad)",
                   "Coordination next to tracking", "final-hold", "Their parameters"):
        assert needle in text, needle


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="chromium not installed")
def test_renders_in_headless_chromium(report, tmp_path):
    _, html, _ = report
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update",
           f"--user-data-dir={tmp_path / 'u'}", "--enable-logging=stderr", "--v=0",
           "--dump-dom", html.resolve().as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert "CONSOLE" not in dom.stderr
    assert dom.stdout.count("<svg") == 2 and dom.stdout.count("<path") > 100
    assert "Metric distributions" in dom.stdout and "Sensitivity" in dom.stdout

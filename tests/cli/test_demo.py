"""The main job end to end (`pvtool demo`) and reproducibility of its outputs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pdfwords import pdf_problems
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.control.registry import matrix_controllers

DATA = Path(__file__).resolve().parents[2] / "data"
runner = CliRunner()


def test_demo_writes_the_main_job(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    a = tmp_path / "a"
    # (without the leave-one-log-out folds, which double the identification time; they
    # are tested in tests/identify/evaluation/test_crossval.py and tests/report/test_tables.py)
    res = runner.invoke(app, ["--quiet", "demo", "--out", str(a), "--data", str(DATA),
                              "--no-cross-validate"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    for f in ("model.toml", "summary.json", "runs/metrics.json", "report.html", "report.pdf"):
        assert (a / f).stat().st_size > 0, f
    assert f"open {a / 'report.html'}" in res.output
    runs = json.loads((a / "runs" / "metrics.json").read_text())["runs"]
    # the paper's 4 scenarios and the overrunning-load one for every matrix controller on
    # both supplies
    assert len(runs) == 5 * 2 * len(matrix_controllers())
    assert sum(r["name"] == "overrunning load" for r in runs) == 2 * len(matrix_controllers())
    # identified model: offside ARC keeps the paper's accuracy bound on the paper's
    # scenarios on its constant supply (the overrunning load's bound is a strict xfail of
    # tests/sim/test_overrunning.py); every run's energy balance closes
    for r in runs:
        if r["controller"] == "offside" and r["supply"] == "constant" and not r["name"]:
            assert r["metrics"]["max_abs_z1"] < 0.01, r["label"]
        assert r["metrics"]["energy_balance_error"] < 0.005, r["label"]
    assert 'date = "2023-11-14"' in (a / "model.toml").read_text()
    if shutil.which("pdftotext"):  # every word of the PDF inside its page, none on another
        problems = pdf_problems(a / "report.pdf")
        assert not problems, {n: p[:5] for n, p in problems.items()}

    # (the same inputs give the same bytes: identification in
    # tests/cli/test_identify_faults.py::test_the_same_log_gives_the_same_bytes, the
    # report in tests/report/test_html.py::test_deterministic_and_generated_default and
    # test_pdf.py::test_deterministic, the runs in tests/sim/test_matrix.py)
    # the demo refuses to overwrite its outputs without --force
    res = runner.invoke(app, ["--quiet", "demo", "--out", str(a), "--data", str(DATA)])
    assert res.exit_code == 2 and "--force" in res.output

"""Text and duplicates from the user's files, through the real CLI in its own process:
``$`` in names drawn by the report, a newline in a path quoted by the run CSV's header,
the same log given twice to identify or as its validation log, an infinite figure in
a sweep's results, a refused Dask scheduler port, RuntimeWarnings beside an error."""

from __future__ import annotations

import csv
import shutil
import time
from pathlib import Path

import pandas as pd
import pytest
from sweepcase import probe_spec

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
LOGS = DATA / "logs"
NAME = "a $x_{$ b"  # mathtext that does not parse
TRAJECTORY = """[trajectory]
name = "{name}"
q0 = -0.3
dq = 0.6
vmax = 1.0
amax = 5.0
jmax = 100.0
t_up = 0.5
t_down = 3.0
t_end = 6.0
"""


def _sweep(pvtool, tmp: Path, name: str = "probe", trajectory: str = "fast") -> Path:
    spec = tmp / "spec.toml"
    spec.write_text(probe_spec(name, trajectory))
    out = tmp / "sw"
    res = pvtool("sweep", "--model", RIG, "--spec", spec, "--out", out, "--workers", "1",
                 timeout=120)
    assert res.returncode == 0, res.stderr
    return out


def test_dollar_signs_in_sweep_and_trajectory_names_are_drawn_as_text(pvtool, tmp_path):
    (tmp_path / "dollar.toml").write_text(TRAJECTORY.format(name=NAME))
    out = _sweep(pvtool, tmp_path, name=NAME, trajectory="dollar.toml")
    html, pdf = tmp_path / "r.html", tmp_path / "r.pdf"
    res = pvtool("report", out, "--out", html, "--out", pdf, timeout=120)
    assert res.returncode == 0, res.stderr
    assert html.is_file() and pdf.is_file()
    assert NAME.replace("$", "") in html.read_text().replace("$", "")


def test_newline_in_the_model_path_stays_in_the_comment_header(pvtool, tmp_path):
    folder = tmp_path / "two\nlines"
    folder.mkdir()
    model = folder / "rig.toml"
    shutil.copy(RIG, model)
    out = tmp_path / "run.csv"
    res = pvtool("simulate", "--model", model, "--trajectory", "fast", "--out", out)
    assert res.returncode == 0, res.stderr
    head = out.read_text().splitlines()[0]
    assert head.startswith("# ") and "two\\nlines" in head
    frame = pd.read_csv(out, comment="#")
    assert len(frame.columns) > 10 and len(frame) == 6000


def test_the_same_log_twice_is_refused_naming_both(pvtool, tmp_path):
    copy = tmp_path / "copy.csv.gz"
    shutil.copy(LOGS / "ident_1.csv.gz", copy)
    res = pvtool("identify", LOGS / "ident_1.csv.gz", copy, "--rig", RIG, "--out",
                 tmp_path / "m.toml")
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(copy) in err and str(LOGS / "ident_1.csv.gz") in err
    res = pvtool("identify", LOGS / "ident_2.csv.gz", LOGS / "ident_2.csv.gz", "--rig", RIG,
                 "--out", tmp_path / "m.toml")
    assert res.returncode == 2 and "given twice" in res.error()
    assert not (tmp_path / "m.toml").exists()


def test_validation_log_among_the_training_logs_is_a_notice(pvtool, tmp_path, short_log):
    copy = tmp_path / "held_out.csv.gz"
    shutil.copy(short_log, copy)
    res = pvtool("identify", short_log, "--validate", copy, "--rig", RIG, "--out",
                 tmp_path / "m.toml", timeout=120)
    assert res.returncode == 0, res.stderr
    notes = [ln for ln in res.stderr.splitlines()
             if ln.startswith("note: the validation log")]
    assert len(notes) == 1 and str(copy) in notes[0] and str(short_log) in notes[0]
    assert "no held-out test" in notes[0]


def test_infinite_metric_in_a_sweep_is_refused_by_the_report(pvtool, tmp_path):
    out = _sweep(pvtool, tmp_path)
    path = out / "results.csv"
    rows = list(csv.reader(path.open()))
    rows[1][rows[0].index("max_abs_z1")] = "inf"
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    res = pvtool("report", out, "--out", tmp_path / "r.html")
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(path) in err and "max_abs_z1 = inf" in err and "not a finite" in err


def test_refused_scheduler_port_is_reported_at_once(pvtool, tmp_path):
    pytest.importorskip("distributed")
    spec = tmp_path / "spec.toml"
    spec.write_text(probe_spec())
    t0 = time.perf_counter()
    res = pvtool("sweep", "--model", RIG, "--spec", spec, "--out", tmp_path / "sw",
                 "--scheduler", "tcp://127.0.0.1:1")
    assert res.returncode == 2, res.stderr
    assert "cannot connect to 127.0.0.1:1" in res.error()
    assert time.perf_counter() - t0 < 20


def test_no_runtime_warning_beside_the_one_line_error(pvtool, tmp_path, short_log):
    rows = pd.read_csv(short_log, comment="#").astype(str)
    rows.iloc[2000, 1] = "1e308"  # an angle no encoder reads: overflows on the way
    log = tmp_path / "huge.csv"
    log.write_text(",".join(rows.columns) + "\n" + rows.to_csv(header=False, index=False))
    res = pvtool("--quiet", "identify", log, "--rig", RIG, "--out", tmp_path / "m.toml",
                 timeout=120)
    assert res.returncode in (1, 2), res.stderr
    assert "RuntimeWarning" not in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.splitlines()) == 1, res.stderr

"""Inputs that real machines produce, through the real CLI: rig tables with
huge knot counts, logs too short to identify, run CSVs cut short, input files that
are FIFOs, devices or too large (behind symlinks, too)."""

from __future__ import annotations

import os
import re
import shutil
import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.fileio import TOML_LIMIT
from pvtool.identify.estimation.preprocess import min_rows
from pvtool.identify.settings import IdentifySettings
from pvtool.model.rigfile import MAX_KNOTS, load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
runner = CliRunner()

#: The v1 table of data/rig.toml.
V1_GRID = re.compile(r"^(\[valves\.v1\].*?\nopening_grid = )\[[^\]]*\](.*?\nK = )\[[^\]]*\]",
                     re.S | re.M)


def _rig_with_knots(tmp: Path, n: int) -> Path:
    grid = [8.0 * i / (n - 1) for i in range(n)]
    K = [6e-7 * g / 8.0 for g in grid]
    text, count = V1_GRID.subn(lambda m: m[1] + "[" + ", ".join(f"{g:.9g}" for g in grid)
                               + "]" + m[2] + "[" + ", ".join(f"{k:.9g}" for k in K) + "]",
                               RIG.read_text())
    assert count == 1
    p = tmp / f"rig_{n}.toml"
    p.write_text(text)
    return p


def _one_error(res) -> str:
    assert "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    return errors[0]


def test_valve_table_with_200001_knots_is_refused_before_any_work(tmp_path):
    rig = _rig_with_knots(tmp_path, 200_001)  # 4 MB: over the TOML limit, never parsed
    out = tmp_path / "run.csv"
    res = runner.invoke(app, ["simulate", "--model", str(rig), "--out", str(out)])
    assert res.exit_code == 2, res.output
    err = _one_error(res)
    assert str(rig) in err and "more than the 1 MiB limit of a TOML input" in err
    assert not out.exists()


def test_valve_table_over_the_knot_limit_names_the_table(tmp_path):
    rig = _rig_with_knots(tmp_path, 20_001)  # under the size limit: the knots are checked
    res = runner.invoke(app, ["simulate", "--model", str(rig), "--out",
                              str(tmp_path / "run.csv")])
    assert res.exit_code == 2, res.output
    err = _one_error(res)
    assert str(rig) in err and "valves.v1.opening_grid" in err
    assert "20001 knots" in err and f"at most {MAX_KNOTS}" in err


def test_knot_limit_is_inclusive(tmp_path):
    assert len(load_rig(_rig_with_knots(tmp_path, MAX_KNOTS)).valves[0].K) == MAX_KNOTS
    res = runner.invoke(app, ["simulate", "--model", str(_rig_with_knots(tmp_path,
                                                                         MAX_KNOTS + 1)),
                              "--out", str(tmp_path / "run.csv")])
    assert res.exit_code == 2 and f"{MAX_KNOTS + 1} knots" in _one_error(res)


HEADER = "t,q2[rad],P1[bar],P2[bar],Ps[bar],Pt[bar],v1,v2,v3,v4,v5"


def _log(tmp: Path, n: int) -> Path:
    rows = [f"{i * 0.001:.4f},-0.1,18.7,3.0,68.0,1.0,0,3.8,0,0,2.0" for i in range(n)]
    p = tmp / f"log_{n}.csv"
    p.write_text("\n".join([HEADER, *rows]) + "\n")
    return p


def test_identify_on_10_and_11_row_logs(tmp_path):
    need = min_rows(0.001, IdentifySettings().preprocess)
    for n in (10, 11, need - 1):
        log = _log(tmp_path, n)
        res = runner.invoke(app, ["identify", str(log), "--rig", str(RIG),
                                  "--out", str(tmp_path / "m.toml")])
        assert res.exit_code == 2, res.output
        err = _one_error(res)
        assert str(log) in err and f"too short to identify: {n} rows, need {need}" in err
        assert not (tmp_path / "m.toml").exists()


def test_validate_on_a_10_row_log(tmp_path):
    held = _log(tmp_path, 10)
    res = runner.invoke(app, ["identify", str(_log(tmp_path, 400)), "--validate", str(held),
                              "--rig", str(RIG), "--out", str(tmp_path / "m.toml")])
    assert res.exit_code == 2, res.output
    err = _one_error(res)
    assert str(held) in err and "too short to identify: 10 rows" in err


def test_the_stated_minimum_is_enough_to_be_identified(tmp_path):
    # min_rows rows pass the length check: what stops this log is its lack of excitation.
    n = min_rows(0.001, IdentifySettings().preprocess)
    res = runner.invoke(app, ["identify", str(_log(tmp_path, n)),
                              "--rig", str(RIG), "--out", str(tmp_path / "m.toml")])
    assert res.exit_code == 2
    assert "no valve is opened" in _one_error(res)
    assert "Warning" not in res.output


@pytest.fixture(scope="module")
def matrix_dir(tmp_path_factory) -> Path:
    """A run matrix written by the real CLI (once for this module; constant supply only,
    which halves its time)."""
    runs = tmp_path_factory.mktemp("matrix") / "runs"
    res = runner.invoke(app, ["-q", "simulate", "--model", str(RIG), "--matrix",
                              "--supply", "constant", "--out", str(runs)])
    assert res.exit_code == 0, res.output
    return runs


def _copy(matrix_dir: Path, tmp: Path) -> tuple[Path, Path]:
    runs = tmp / "runs"
    shutil.copytree(matrix_dir, runs)
    return runs, runs / "slow_25kg_offside.csv"


def _report(runs: Path, tmp: Path):
    return runner.invoke(app, ["report", str(runs), "--out", str(tmp / "report.html")])


def test_report_on_a_run_cut_at_a_line_boundary(matrix_dir, tmp_path):
    runs, run = _copy(matrix_dir, tmp_path)
    lines = run.read_bytes().splitlines(keepends=True)
    run.write_bytes(b"".join(lines[:len(lines) // 2]))  # half the run, whole lines
    res = _report(runs, tmp_path)
    assert res.exit_code == 2, res.output  # was exit 0 and a report on half a run
    err = _one_error(res)
    assert str(run) in err and "run file shorter than its metrics say" in err
    assert not (tmp_path / "report.html").exists()


def test_report_on_a_run_cut_mid_line(matrix_dir, tmp_path):
    runs, run = _copy(matrix_dir, tmp_path)
    data = run.read_bytes()
    for cut in (len(data) // 2, len(data) - 3):
        run.write_bytes(data[:cut])
        res = _report(runs, tmp_path)
        assert res.exit_code == 2, res.output
        err = _one_error(res)
        assert str(run) in err and "looks truncated" in err
        assert "np.float64" not in err and "nan" not in err
    assert not (tmp_path / "report.html").exists()


def test_a_non_finite_number_is_plain_text(matrix_dir, tmp_path):
    runs, run = _copy(matrix_dir, tmp_path)
    lines = run.read_text().splitlines(keepends=True)
    header = lines[0].rstrip("\n").split(",")
    row = lines[5].split(",")
    row[header.index("P1")] = "nan"
    lines[5] = ",".join(row)
    run.write_text("".join(lines))
    err = _one_error(_report(runs, tmp_path))
    assert "column 'P1', line 6: not a finite number (nan)" in err
    assert "np.float64" not in err


LOG = DATA / "logs" / "ident_1.csv.gz"
#: A command line per TOML input option, ``{bad}`` where the input goes.
TOML_OPTIONS = {
    "--model": ["simulate", "--model", "{bad}", "--out", "{tmp}/run.csv"],
    "--gains": ["simulate", "--model", RIG, "--gains", "{bad}", "--out", "{tmp}/run.csv"],
    "--trajectory": ["simulate", "--model", RIG, "--trajectory", "{bad}", "--out",
                     "{tmp}/run.csv"],
    "--spec": ["sweep", "--model", RIG, "--spec", "{bad}", "--out", "{tmp}/sweep"],
    "--settings": ["identify", LOG, "--rig", RIG, "--settings", "{bad}", "--out",
                   "{tmp}/model.toml"],
    "--columns": ["identify", LOG, "--rig", RIG, "--columns", "{bad}", "--out",
                  "{tmp}/model.toml"],
}


def _args(option: str, bad: Path, tmp: Path) -> list[str]:
    return [str(a).format(bad=bad, tmp=tmp) for a in TOML_OPTIONS[option]]


@pytest.mark.parametrize("behind_a_symlink", [False, True], ids=["fifo", "symlink-to-fifo"])
@pytest.mark.parametrize("option", list(TOML_OPTIONS))
def test_a_fifo_as_toml_input_is_refused_not_opened(pvtool, tmp_path, option,
                                                     behind_a_symlink):
    fifo = tmp_path / "input.toml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer comes
    bad = fifo
    if behind_a_symlink:
        bad = tmp_path / "link.toml"
        bad.symlink_to(fifo)
    res = pvtool(*_args(option, bad, tmp_path), timeout=60)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(bad) in err and "not a regular file (a FIFO)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        {"input.toml", bad.name})  # no output, no output folder


def test_dev_zero_as_a_sweeps_trajectory_is_refused(pvtool, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(textwrap.dedent("""
        [sweep]
        format = 1
        samples = 4

        [[scenario]]
        trajectory = "/dev/zero"
        controllers = ["offside"]

        [parameters]
        beta = {uniform = [0.7, 1.3]}
    """))
    res = pvtool("sweep", "--model", RIG, "--spec", spec, "--out", tmp_path / "sweep",
                 timeout=60, memory=3 << 30)  # it grew without bound: fail, do not swap
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(spec) in err and "/dev/zero: not a regular file (a character device)" in err
    assert not (tmp_path / "sweep").exists()


def _padded_rig(tmp: Path, size: int) -> Path:
    text = RIG.read_text()
    pad = size - len(text.encode())
    path = tmp / f"rig_{size}.toml"
    path.write_text(text + "#" * (pad - 1) + "\n")
    assert path.stat().st_size == size
    return path


def test_toml_size_limit_is_inclusive_and_stated(pvtool, tmp_path):
    out = tmp_path / "run.csv"
    big = _padded_rig(tmp_path, TOML_LIMIT + 1)
    res = pvtool("simulate", "--model", big, "--out", out)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(big) in err and "more than the 1 MiB limit of a TOML input" in err
    assert not out.exists()
    link = tmp_path / "model.toml"  # a symlink to a regular file is read
    link.symlink_to(_padded_rig(tmp_path, TOML_LIMIT))
    res = pvtool("-q", "simulate", "--model", link, "--out", out)
    assert res.returncode == 0, res.stderr
    assert out.read_text().startswith("#")

"""Gains files through the real CLI: ``--print-gains`` writes a file ``--gains`` reads
back, the settings change the run, single-run CSVs and metrics.json record them, and bad
files are one-line errors with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.control.gainsfile import load_settings
from pvtool.control.settings import ControllerSettings

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
runner = CliRunner()


def _invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def _simulate(out: Path, *extra: str):
    return _invoke("simulate", "--model", str(RIG), "--trajectory", "slow", "--payload",
                   "25", "--controller", "offside", "--out", str(out), *extra)


def _header_gains(csv: Path) -> str:
    """The gains file in a run CSV's ``# `` header (the first line says what ran)."""
    lines = []
    for line in csv.read_text().splitlines()[1:]:
        if not line.startswith("#"):
            break
        lines.append(line[2:] if line.startswith("# ") else line[1:])
    return "\n".join(lines) + "\n"


def test_print_gains_is_a_complete_gains_file(tmp_path):
    res = _invoke("simulate", "--print-gains")
    assert res.exit_code == 0, res.output
    for table in ("[gains]", "[arc]", "[regulator]", "[modes]", "[valve_level]"):
        assert table in res.output
    path = tmp_path / "gains.toml"
    path.write_text(res.output)
    assert load_settings(path) == ControllerSettings()


def test_gains_change_the_run_and_are_recorded(tmp_path):
    # no adaptation of th1: the 25 kg payload stays unknown (th1 keeps its start, 1)
    gains = tmp_path / "frozen.toml"
    gains.write_text("[arc]\ngamma = [0.0, 0.0, 0.0, 6.3e-3, 6.6e-8, 0.0]\n")
    frozen, default = tmp_path / "frozen.csv", tmp_path / "default.csv"
    res = _simulate(frozen, "--gains", str(gains))
    assert res.exit_code == 0, res.output
    assert _simulate(default).exit_code == 0
    f = pd.read_csv(frozen, comment="#")
    d = pd.read_csv(default, comment="#")
    assert f["th1"].min() == f["th1"].max() == 1.0
    # with the default rates th1 moves from 1 towards the loaded 0.44 (Jc/M)
    assert d["th1"].iloc[-1] < 0.6
    # the header names the file and holds the complete settings that ran
    first = frozen.read_text().splitlines()[0]
    assert first.startswith("# pvtool") and str(gains) in first
    back = tmp_path / "back.toml"
    back.write_text(_header_gains(frozen))
    assert load_settings(back) == load_settings(gains)
    back.write_text(_header_gains(default))
    assert load_settings(back) == ControllerSettings()


def test_matrix_records_gains(tmp_path):
    gains = tmp_path / "g.toml"
    gains.write_text("[regulator]\nkp = 70.0\n")
    res = _invoke("simulate", "--model", str(RIG), "--matrix", "--supply", "constant",
                  "--out", str(tmp_path / "runs"), "--gains", str(gains))
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "runs" / "metrics.json").read_text())
    assert doc["settings"]["regulator"]["kp"] == 70.0
    assert doc["settings"]["arc"]["k1"] == ControllerSettings().arc.k1
    assert doc["gains"]["path"] == str(gains)
    assert len(doc["gains"]["sha256"]) == 64


def _assert_user_error(res, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    err = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(err) == 1, res.output
    for n in needles:
        assert n in err[0], (n, err[0])


def test_bad_gains_files(tmp_path):
    out = tmp_path / "run.csv"
    cases = {
        "[arc]\nk4 = 1.0\n": "arc.k4",
        "[arcs]\nk1 = 1.0\n": "[arcs]",
        "[arc]\nk1 = 'fast'\n": "arc.k1",
        "[arc]\ngamma = [1.0, 2.0]\n": "arc.gamma",
        "[gains]\nformat = 99\n": "newer pvtool",
        "[arc\nk1 = 1\n": "",
        "[arc]\nk1 = -1.0\n": "arc.k1 must be > 0",
        "[arc]\nth1_bounds = [1.2, 0.4]\n": "arc.th1_bounds",
        "[arc]\nth1_init = 2.0\n": "arc.th1_init",
        "[regulator]\ngamma_p = [-1.0, 0.0]\n": "regulator.gamma_p[0]",
        "[modes]\nv_off = 0.001\n": "v_on",
        "[valve_level]\nboost_band = [0.5, 0.9]\n": "valve_level.boost_band",  # gone
        "[modes]\ndwell = -0.01\n": "modes.dwell must be >= 0",
        "[regulator]\nki = -1.0\n": "regulator.ki must be >= 0",
        "[arc]\naccel_observer = -1.0\n": "arc.accel_observer must be >= 0",
    }
    for i, (text, needle) in enumerate(cases.items()):
        gains = tmp_path / f"bad{i}.toml"
        gains.write_text(text)
        _assert_user_error(_simulate(out, "--gains", str(gains)), str(gains), needle)
        assert not out.exists()
    _assert_user_error(_simulate(out, "--gains", str(tmp_path / "missing.toml")),
                       "missing.toml")

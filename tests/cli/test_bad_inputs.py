"""A corpus of malformed inputs, each through the real CLI: one-line message naming the
file and the key / column / row, exit code 2, no traceback, no output written."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
HEADER = "t,q2[rad],P1[bar],P2[bar],Ps[bar],Pt[bar],v1,v2,v3,v4,v5"
runner = CliRunner()


def _rows(n: int = 50, start: int = 0) -> list[str]:
    return [f"{(start + i) * 0.001:.4f},-0.1,18.7,3.0,68.0,1.0,0,3.8,0,0,2.0" for i in range(n)]


def _log(tmp: Path, name: str, text: str | bytes) -> Path:
    p = tmp / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


LOGS = {
    "empty": ("", []),
    "header_only": (HEADER + "\n", ["no data"]),
    "binary": (gzip.compress(b"\x00\x01\xff" * 300)[:200], []),
    "missing_column": ("\n".join([HEADER.replace(",v3", "")] +
                                 [r.rsplit(",", 3)[0] + ",0,2.0" for r in _rows()]) + "\n",
                       ["v3"]),
    "duplicate_column": ("\n".join([HEADER + ",P1[kPa]"] + [r + ",1870" for r in _rows()])
                         + "\n", ["P1"]),
    "unknown_unit": ("\n".join([HEADER.replace("P1[bar]", "P1[atm]")] + _rows()) + "\n",
                     ["P1", "atm"]),
    "nan_run": ("\n".join([HEADER] + _rows(20) + [r.replace(",3.0,", ",nan,") for r in
                                                  _rows(5, 20)] + _rows(25, 25)) + "\n",
                ["P2", "21-25"]),
    "time_backwards": ("\n".join([HEADER] + _rows(30) + _rows(20, 10)) + "\n", ["t", "31"]),
    "absurd_pressure": ("\n".join([HEADER] + _rows(30) + [r.replace(",18.7,", ",9e9,") for r
                                                          in _rows(1, 30)] + _rows(19, 31))
                        + "\n", ["P1", "31"]),
}


@pytest.mark.parametrize("case", sorted(LOGS))
def test_bad_log(tmp_path, case):
    text, needles = LOGS[case]
    log = _log(tmp_path, f"{case}.csv", text)
    out = tmp_path / "model.toml"
    res = runner.invoke(app, ["identify", str(log), "--rig", str(RIG), "--out", str(out)],
                        catch_exceptions=False)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    assert f"{case}.csv" in errors[0]
    for n in needles:
        assert n in errors[0], (n, errors[0])
    assert not out.exists()


def _rig_variant(tmp: Path, old: str, new: str) -> Path:
    text = RIG.read_text()
    assert old in text
    p = tmp / "rig.toml"
    p.write_text(text.replace(old, new, 1))
    return p


RIGS = {
    "missing_key": ("stroke = 0.254", "", ["cylinder.stroke"]),
    "wrong_type": ("A1 = 2.027e-3", 'A1 = "big"', ["cylinder.A1"]),
    "negative_area": ("A2 = 1.069e-3", "A2 = -1.069e-3", ["cylinder.A2"]),
    "newer_format": ("format = 1", "format = 7", ["rig.format", "newer"]),
}


@pytest.mark.parametrize("case", sorted(RIGS))
@pytest.mark.parametrize("command", ["simulate", "identify"])
def test_bad_rig(tmp_path, case, command):
    old, new, needles = RIGS[case]
    rig = _rig_variant(tmp_path, old, new)
    if command == "simulate":
        args = ["simulate", "--model", str(rig), "--out", str(tmp_path / "run.csv")]
    else:
        args = ["identify", str(DATA / "logs" / "validation.csv.gz"), "--rig", str(rig),
                "--out", str(tmp_path / "model.toml")]
    res = runner.invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "rig.toml" in errors[0], res.output
    for n in needles:
        assert n in errors[0], (n, errors[0])
    assert not (tmp_path / "run.csv").exists() and not (tmp_path / "model.toml").exists()

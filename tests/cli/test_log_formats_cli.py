"""``pvtool identify`` on logs as rigs write them, through the real CLI:
channel maps, dialect options, the sensor tolerance of the rig file, a missing extra, a
units row with --drop-bad-rows, UTF-16, and logs that cannot be read (a directory, a path
under a regular file, a FIFO: cases root cannot bypass). Each bad case: exit 2, one line
naming the file and the key, channel or row, nothing written."""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.readers import extras as extras_module

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
runner = CliRunner()

NAMES = ["Zeit", "Winkel", "Boom_P_head", "Boom_P_rod", "P_supply", "P_tank",
         "U_CV1", "U_CV2", "U_CV3", "U_CV4", "U_CV5"]
UNITS = ["s", "rad", "bar", "bar", "bar", "bar", "V", "V", "V", "V", "V"]
MAP = ('[columns]\nt = { channel = "Zeit" }\nq2 = { channel = "Winkel" }\n'
       'P1 = { channel = "Boom_P_head" }\nP2 = { channel = "Boom_P_rod" }\n'
       'Ps = { channel = "P_supply" }\nPt = { channel = "P_tank" }\n'
       + "".join(f'v{i} = {{ channel = "U_CV{i}" }}\n' for i in range(1, 6)))


def rows(n: int = 60, p2: str = "3,0", bad_row: int | None = None) -> list[str]:
    """Semicolon rows with decimal commas; ``bad_row`` (0-based) reads P2 = -3 bar."""
    return [f"{i * 0.001:.3f};-0,1;18,7;{'-3,0' if i == bad_row else p2};68,0;1,0;0;3,8;0;0;2,0"
            .replace(f"{i * 0.001:.3f}", f"{i * 0.001:.3f}".replace(".", ","))
            for i in range(n)]


def daq_log(tmp: Path, name: str = "daq.csv", bad_row: int | None = 30,
            units: bool = True, encoding: str = "utf-8") -> Path:
    lines = ["Pruefstand B, Messung 7", ";".join(NAMES)]
    lines += [";".join(UNITS)] if units else []
    lines += rows(bad_row=bad_row)
    path = tmp / name
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode(encoding))
    return path


def run(tmp: Path, *args: str, rig: Path = RIG):
    out = tmp / "model.toml"
    res = runner.invoke(app, ["identify", *args, "--rig", str(rig), "--out", str(out)],
                        catch_exceptions=False)
    assert "Traceback" not in res.output
    assert not out.exists()
    return res


def one_error(res) -> str:
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    return errors[0]


def test_channel_map_title_line_units_row_read(tmp_path):
    """The map beside the log finds the header under a title line, the units row gives
    bar, and the reading -3 bar of P2 in data row 31 is beyond the tolerance: the error
    names the file, the channel, the signal and the row, in bar."""
    log = daq_log(tmp_path)
    (tmp_path / "columns.toml").write_text(MAP)
    error = one_error(run(tmp_path, str(log)))
    assert ("daq.csv: column 'Boom_P_rod' (P2), data row 31 (line 34): pressure -3 bar"
            in error)


def test_units_row_with_drop_bad_rows(tmp_path):
    """With --drop-bad-rows the units row is read as units, not dropped as a bad row (which
    would read bar as Pa)."""
    log = daq_log(tmp_path)
    (tmp_path / "columns.toml").write_text(MAP)
    error = one_error(run(tmp_path, str(log), "--drop-bad-rows"))
    assert "pressure -3 bar" in error and "data row 31" in error


def test_utf16_log_is_read(tmp_path):
    """A UTF-16 log is read, not refused as binary data (the error is the log's own, in data
    row 31)."""
    log = daq_log(tmp_path, encoding="utf-16")
    (tmp_path / "columns.toml").write_text(MAP)
    error = one_error(run(tmp_path, str(log)))
    assert "data row 31" in error and "binary" not in error


def test_columns_option_and_dialect_options(tmp_path):
    log = daq_log(tmp_path, units=False)
    given = tmp_path / "rig_b.toml"
    given.write_text(MAP.replace('"Boom_P_rod" }', '"Boom_P_rod", unit = "bar" }'))
    error = one_error(run(tmp_path, str(log), "--columns", str(given), "--separator", ";",
                          "--decimal", ","))
    assert "column 'Boom_P_rod' (P2), data row 31 (line 33): pressure -3 bar" in error
    error = one_error(run(tmp_path, str(log), "--columns", str(given), "--separator", "|"))
    assert "separator '|'" in error
    error = one_error(run(tmp_path, str(log), "--columns", str(tmp_path / "none.toml")))
    assert "none.toml: no such file" in error


def test_map_errors_name_the_key_and_the_channels(tmp_path):
    log = daq_log(tmp_path)
    (tmp_path / "columns.toml").write_text(MAP.replace('"Winkel"', '"Angle"')
                                           .replace("Pt = {", "Pt = { unit = \"bar\",", 1))
    error = one_error(run(tmp_path, str(log)))
    assert "columns.q2" in error and "'Angle' not in the file" in error
    assert "'Zeit', 'Winkel', 'Boom_P_head'" in error
    (tmp_path / "columns.toml").write_text(MAP + 'Q9 = { channel = "Zeit" }\n')
    assert "columns.Q9: unknown signal" in one_error(run(tmp_path, str(log)))
    (tmp_path / "columns.toml").write_text(MAP.replace('"Zeit" }', '"Zeit", unit = "min" }'))
    error = one_error(run(tmp_path, str(log)))
    assert "columns.t.unit" in error and "'min'" in error and "ms" in error


def test_vacuum_tolerance_from_the_rig_file(tmp_path):
    """-1.2 bar is within the default tolerance but not within the rig's 0.1 bar."""
    log = tmp_path / "log.csv"
    log.write_text("t,q2,P1[bar],P2[bar],Ps[bar],Pt[bar],v1,v2,v3,v4,v5\n" + "".join(
        f"{i * 0.001:.3f},-0.1,18.7,{-1.2 if i == 40 else 3.0},68,1,0,3.8,0,0,2\n"
        for i in range(60)))
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.read_text().replace("vacuum_tolerance = 50000.0",
                                           "vacuum_tolerance = 10000.0"))
    error = one_error(run(tmp_path, str(log), rig=rig))
    assert "log.csv: column 'P2[bar]', data row 41 (line 42): pressure -1.2 bar" in error
    assert "tolerance 0.1 bar" in error
    rig.write_text(RIG.read_text().replace("vacuum_tolerance = 50000.0",
                                           "vacuum_tolerance = -1.0"))
    assert "sensors.vacuum_tolerance" in one_error(run(tmp_path, str(log), rig=rig))


def test_missing_extra_through_the_cli(tmp_path, monkeypatch):
    """Works whether or not npTDMS is installed: its import is made to fail."""
    log = tmp_path / "rig.tdms"
    log.write_bytes(b"TDSm" + bytes(60))
    real = importlib.import_module

    def without(name, *args, **kwargs):
        if name == "nptdms":
            raise ImportError("No module named 'nptdms'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(extras_module.importlib, "import_module", without)
    error = one_error(run(tmp_path, str(log)))
    assert "rig.tdms: reading TDMS files needs the optional package nptdms" in error
    assert "pip install 'pvtool[tdms]'" in error


@pytest.mark.parametrize("case", ["directory", "under_a_file", "fifo", "missing"])
@pytest.mark.parametrize("suffix", [".csv", ".tdms"])
def test_unreadable_log(tmp_path, case, suffix):
    """An unreadable log is one line, exit 2 (these cases hold for root too)."""
    if case == "directory":
        log = tmp_path / f"log{suffix}"
        log.mkdir()
        needle = "is a directory"
    elif case == "under_a_file":
        (tmp_path / "plain").write_text("x")
        log = tmp_path / "plain" / f"log{suffix}"
        needle = "cannot read file: Not a directory"
    elif case == "fifo":
        log = tmp_path / f"log{suffix}"
        os.mkfifo(log)
        needle = "not a regular file"
    else:
        log = tmp_path / f"log{suffix}"
        needle = "file not found"
    error = one_error(run(tmp_path, str(log)))
    assert str(log) in error and needle in error

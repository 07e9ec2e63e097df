"""A pressure channel in a unit that is valid but wrong (bar labelled kPa: every reading
within the physical range, 100x too low) is refused before any fit, in every reader,
through the real command line: exit 2, one line naming the file, the channel, the unit
it was read as and the unit that fits (docs/rig-logs.md, "Units that fit the rig").
With the fix the message gives, the same file identifies the model of the correct log.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from logwriters import DEFAULT_UNITS, FORMATS, channel_name, in_units, write_log
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.readers import COLUMNS, read_log
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "data" / "rig.toml"
runner = CliRunner()

#: (signal, the unit its values are in, the unit the file labels them with): factors of
#: 10, 14.5, 100 and 1000 either way; each is refused by the range checks (100 MPa) or by
#: the checks against the rig (supply, tank, the boom's equation of motion).
MIXUPS = [("P1", "bar", "kPa"), ("P1", "psi", "bar"), ("P2", "MPa", "bar"),
          ("P2", "bar", "psi"), ("Ps", "bar", "kPa"), ("Ps", "MPa", "kPa"),
          ("Ps", "bar", "MPa"), ("Pt", "kPa", "bar")]


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> dict[str, np.ndarray]:
    """The SI data of a 5 s synthetic log with 25 kg."""
    out = tmp_path_factory.mktemp("short")
    (path,) = synthesize_logs(load_rig(RIG), load_rig(ROOT / "data" / "truth.toml"), out,
                              SynthSettings(specs=(LogSpec("short.csv.gz", 5.0, 25.0,
                                                           q0=-0.2),)))
    log = read_log(path)
    return {s: log.data[s].to_numpy() for s in COLUMNS}


def identify(log: Path, *args: str):
    out = log.parent / "model.toml"
    res = runner.invoke(app, ["identify", str(log), "--rig", str(RIG), "--out", str(out),
                              "--summary", str(log.parent / "summary.json"),
                              "--no-cross-validate", *args])
    assert "Traceback" not in res.output and "internal error" not in res.output
    return res, out


def one_error(res) -> str:
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    return errors[0]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize(("signal", "true", "label"), MIXUPS,
                         ids=[f"{s}-{t}-as-{u}" for s, t, u in MIXUPS])
def test_a_pressure_channel_in_the_wrong_unit_is_refused(tmp_path, short, fmt, signal, true,
                                                          label):
    units = {**DEFAULT_UNITS, signal: true}
    labels = {**DEFAULT_UNITS, signal: label}
    path = write_log(fmt, tmp_path, in_units(short, units), labels)
    res, out = identify(path)
    error = one_error(res)
    assert error.startswith(f"error: {path}: column '{channel_name(fmt, signal, label)}'")
    assert not out.exists()
    if "outside the physical range" in error:  # the range checks: 100 MPa and above
        assert "all values of the column would be in range in" in error
    else:
        assert f"read as {label}, " in error and f"its values fit in {true}: " in error
        assert f'{signal} = {{ channel = "{channel_name(fmt, signal, label)}", unit = ' \
               f'"{true}" }}' in error


def test_the_fix_of_the_message_identifies_the_log(tmp_path, short):
    """P1 in bar labelled kPa in a TDMS file: refused, the map entry the message gives
    read beside it, the model of the correct log (the same file in bar)."""
    right = write_log("tdms", tmp_path / "right", in_units(short, DEFAULT_UNITS),
                      DEFAULT_UNITS)
    res, out = identify(right)
    assert res.exit_code == 0, res.output
    expected = json.loads((right.parent / "summary.json").read_text())
    wrong = write_log("tdms", tmp_path / "wrong", in_units(short, DEFAULT_UNITS),
                      {**DEFAULT_UNITS, "P1": "kPa"})
    error = one_error(identify(wrong)[0])
    assert "the boom's equation of motion" in error and "x 9" in error
    entry = error.split("(in a channel map: ")[1].split(")")[0]
    (wrong.parent / "columns.toml").write_text(f"[columns]\n{entry}\n")
    res, out = identify(wrong)
    assert res.exit_code == 0, res.output
    got = json.loads((wrong.parent / "summary.json").read_text())
    assert got["beta"]["value"] == pytest.approx(expected["beta"]["value"], rel=1e-9)
    for name, valve in expected["valves"].items():
        np.testing.assert_allclose(got["valves"][name]["K"], valve["K"], rtol=1e-9)


def test_without_payload_readings_too_low_for_the_empty_boom_are_refused(tmp_path, short):
    """No payload_kg: the payload is unknown, yet a head pressure 100x too low cannot hold
    even the empty boom; the correct log without payload is not refused."""
    path = write_log("parquet", tmp_path / "ok", in_units(short, DEFAULT_UNITS),
                     DEFAULT_UNITS, payload=None)
    res, _ = identify(path)
    assert res.exit_code == 0, res.output
    path = write_log("parquet", tmp_path / "bad", in_units(short, DEFAULT_UNITS),
                     {**DEFAULT_UNITS, "P1": "kPa"}, payload=None)
    error = one_error(identify(path)[0])
    assert "no payload (none given)" in error and "its values fit in bar" in error


def test_an_angle_in_degrees_labelled_rad_is_refused(tmp_path, short):
    units = {**DEFAULT_UNITS, "q2": "deg"}
    path = write_log("csv", tmp_path, in_units(short, units), DEFAULT_UNITS)
    error = one_error(identify(path)[0])
    assert f"error: {path}: column 'q2[rad]': read as rad, boom angle from" in error
    assert "its values fit in deg" in error


def test_one_angle_sample_out_of_any_range_is_named(pvtool, tmp_path):
    """A single glitch of the angle (1e308 rad in one row) passes the percentile check of
    the units but is no boom angle: exit 2 naming the column, the value and its time."""
    import gzip

    lines = gzip.decompress((ROOT / "data" / "logs" / "validation.csv.gz").read_bytes()
                            ).decode().splitlines()
    h = next(i for i, line in enumerate(lines) if line.startswith("t,"))
    fields = lines[h + 501].split(",")
    fields[1] = "1e308"
    lines[h + 501] = ",".join(fields)
    path = tmp_path / "glitch.csv"
    path.write_text("\n".join(lines) + "\n")
    res = pvtool("identify", path, "--rig", RIG, "--out", tmp_path / "m.toml", timeout=60)
    assert res.returncode == 2
    assert "column 'q2' (rad): 1 sample(s) out of any boom angle" in res.error()
    assert "1e+308 rad" in res.error()

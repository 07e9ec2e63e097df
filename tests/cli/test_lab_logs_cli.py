"""Logs as labs export them, through the real command line (``python -m pvtool.cli`` in a
subprocess): text in cp1252, UTF-16 or UTF-8 with a BOM; MATLAB v7.3 with text and other
variables that are not channels; time columns of date-times or epoch seconds (Parquet
timestamps, ISO 8601 text); TDMS and German CSV logs without a channel map, refused with
the fix, then identified with the map ``pvtool columns`` wrote and the test filled in.

Every log holds the same 5 s of synthetic data as a CSV log in pvtool's names, and its
identification must give that log's model; a refusal is exit 2 with one line naming the
file, the channel or key and the fix, and no traceback."""

from __future__ import annotations

import codecs
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

from pvtool.identify.readers import COLUMNS, read_log
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs
from pvtool.tomlfile import toml_string

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "data" / "rig.toml"
SHORT = LogSpec("short.csv.gz", 5.0, 25.0, q0=-0.2)
LAB = {"t": "Zeit", "q2": "Winkel", "P1": "Druck_Kopf", "P2": "Druck_Stange",
       "Ps": "Druck_Versorgung", "Pt": "Druck_Tank", **{f"v{i}": f"U_V{i}" for i in range(1, 6)}}
UNITS = {"t": "s", "q2": "rad", "P1": "bar", "P2": "bar", "Ps": "bar", "Pt": "bar",
         **{f"v{i}": "V" for i in range(1, 6)}}
FACTOR = {"s": 1.0, "rad": 1.0, "bar": 1e5, "V": 1.0}
MAP = "[columns]\n" + "".join(f"{s} = {{ channel = {toml_string(c)} }}\n"
                              for s, c in LAB.items())
START = pd.Timestamp("2026-03-01T10:00:00")
EPOCH = 1772359200.0  # 2026-03-01T10:00:00 UTC


def pvtool(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    res = subprocess.run([sys.executable, "-m", "pvtool.cli", *args], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=600)
    assert "Traceback" not in res.stderr, res.stderr
    return res


def identify(log: Path, *args: str) -> tuple[subprocess.CompletedProcess, Path]:
    out = log.parent / f"{log.name}.summary.json"
    res = pvtool("identify", str(log), *args, "--rig", str(RIG), "--out",
                 str(log.parent / f"{log.name}.model.toml"), "--summary", str(out),
                 "--no-cross-validate", cwd=log.parent)
    return res, out


def figures(summary: Path) -> np.ndarray:
    """The identified bulk modulus, deadbands and flow tables of a summary.json."""
    doc = json.loads(summary.read_text())
    out = [doc["beta"]["value"]]
    for name in sorted(doc["valves"]):
        valve = doc["valves"][name]
        out += [valve["deadband"]["value"], *valve["K"]]
    return np.asarray(out, dtype=float)


def one_error(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 2, res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.stderr
    return errors[0]


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The SI data of a 5 s synthetic log (25 kg) and the figures identified from it."""
    out = tmp_path_factory.mktemp("short")
    (path,) = synthesize_logs(load_rig(RIG), load_rig(ROOT / "data" / "truth.toml"), out,
                              SynthSettings(specs=(SHORT,)))
    cols = {s: read_log(path).data[s].to_numpy() for s in COLUMNS}
    res, summary = identify(path)
    assert res.returncode == 0, res.stderr
    return cols, figures(summary)


def assert_same_model(res: subprocess.CompletedProcess, summary: Path, expected: np.ndarray,
                      rtol: float = 1e-6) -> None:
    assert res.returncode == 0, res.stderr
    np.testing.assert_allclose(figures(summary), expected, rtol=rtol, atol=1e-14)


def daq_export(cols, titles: tuple[str, ...] = ("Prüfstand B – Bediener Müller",)) -> str:
    """A German DAQ export: title lines, the lab's names, ``;``, decimal commas, a units
    row (bar), the payload as a metadata comment."""
    lines = ["# payload_kg = 25", *titles, ";".join(LAB[s] for s in COLUMNS),
             ";".join(UNITS[s] for s in COLUMNS)]
    lines += [";".join(repr(float(cols[s][r] / FACTOR[UNITS[s]])).replace(".", ",")
                       for s in COLUMNS) for r in range(cols["t"].size)]
    return "\r\n".join(lines) + "\r\n"


@pytest.mark.parametrize(("encoding", "note"), [
    ("cp1252", "read as Windows-1252 (cp1252)"),
    ("utf-16", "read as UTF-16 LE text"),
    ("utf-16-be BOM", "read as UTF-16 BE text"),
    ("utf-8-sig", None),
])
def test_encodings_of_lab_exports(tmp_path, short, encoding, note):
    cols, expected = short
    text = daq_export(cols)
    path = tmp_path / "export.csv"
    path.write_bytes(codecs.BOM_UTF16_BE + text.encode("utf-16-be")
                     if encoding == "utf-16-be BOM" else text.encode(encoding))
    (tmp_path / "map.toml").write_text(MAP)
    res, summary = identify(path, "--columns", str(tmp_path / "map.toml"))
    assert_same_model(res, summary, expected)
    notes = [ln for ln in res.stderr.splitlines() if "read as" in ln]
    assert len(notes) == (note is not None), res.stderr
    assert note is None or notes[0].startswith(f"note: {path.name}: ") and note in notes[0]


def test_unknown_encoding_in_the_map(tmp_path, short):
    path = tmp_path / "export.csv"
    path.write_bytes(daq_export(short[0]).encode("cp1252"))
    given = tmp_path / "map.toml"
    given.write_text(MAP + '[format]\nencoding = "cp-1252x"\n')
    error = one_error(identify(path, "--columns", str(given))[0])
    assert error == (f"error: {given}: format.encoding: unknown text encoding 'cp-1252x' "
                     '(e.g. "utf-8", "cp1252", "latin-1", "utf-16")')


def test_mat73_with_text_variables(tmp_path, short):
    cols, expected = short
    path = tmp_path / "log.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        for s in COLUMNS:
            f.create_dataset(s, data=cols[s][None, :]).attrs["MATLAB_class"] = np.bytes_(
                "double")
        f.create_dataset("payload_kg", data=np.array([[25.0]])).attrs["MATLAB_class"] = \
            np.bytes_("double")
        f.create_dataset("operator", data=np.array([ord(c) for c in "Müller"], np.uint16)
                         [:, None]).attrs["MATLAB_class"] = np.bytes_("char")
        f.create_dataset("notes", shape=(1, 2), dtype=h5py.ref_dtype).attrs[
            "MATLAB_class"] = np.bytes_("cell")
        f.create_group("setup").attrs["MATLAB_class"] = np.bytes_("struct")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116))
    res, summary = identify(path)
    assert_same_model(res, summary, expected)
    assert (f"note: {path.name}: variables that are not channels: 'operator', 'payload_kg' read "
            "as metadata; 'setup' (struct), 'notes' (cell) skipped") in res.stderr


def _parquet(path: Path, cols, t: pa.Array) -> Path:
    arrays = [t] + [pa.array(cols[s]) for s in COLUMNS[1:]]
    table = pa.Table.from_arrays(arrays, names=list(COLUMNS))
    pq.write_table(table.replace_schema_metadata({"payload_kg": "25"}), path)
    return path


def _csv(path: Path, cols, times: list[str]) -> Path:
    lines = ["# payload_kg = 25", ",".join(COLUMNS)]
    lines += [",".join([times[r], *(repr(float(cols[s][r])) for s in COLUMNS[1:])])
              for r in range(len(times))]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("case", ["parquet timestamp[ns]", "parquet timestamp[us]",
                                  "csv ISO 8601", "csv epoch seconds"])
def test_time_columns(tmp_path, short, case):
    cols, expected = short
    stamps = START + pd.to_timedelta(np.round(cols["t"] * 1e6), unit="us")
    if case.startswith("parquet"):
        unit = case[-3:-1]
        path = _parquet(tmp_path / "log.parquet", cols,
                        pa.array(stamps.to_numpy(f"datetime64[{unit}]"), pa.timestamp(unit)))
        detected = "date-times (first 2026-03-01T10:00:00.000)"
    elif case == "csv ISO 8601":
        path = _csv(tmp_path / "log.csv", cols, [s.isoformat(timespec="microseconds")
                                                 for s in stamps])
        detected = "ISO 8601 date-times (first 2026-03-01T10:00:00.000000)"
    else:
        path = _csv(tmp_path / "log.csv", cols, [repr(EPOCH + float(t)) for t in cols["t"]])
        detected = "epoch time stamps (first 1772359200 s, 2026-03-01T10:00:00.000 UTC)"
    res, summary = identify(path)
    assert_same_model(res, summary, expected)
    assert f"note: {path.name}: column 't': {detected} read as" in res.stderr


def _tdms(path: Path, cols) -> Path:
    objects = [RootObject(properties={"payload_kg": 25.0}), GroupObject("Analog")]
    objects += [ChannelObject("Analog", LAB[s], cols[s] / FACTOR[UNITS[s]],
                              properties={"unit_string": UNITS[s]}) for s in COLUMNS]
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)
    return path


def _fill(skeleton: str) -> str:
    """The skeleton with the lab's channel of each signal, as a user fills it in."""
    def channel(match: re.Match) -> str:
        return f"{match.group(1)} = {{ channel = {toml_string(LAB[match.group(1)])} }}"

    return re.sub(r'^(?:# )?(\w+)\s*= \{ channel = "" \}', channel, skeleton, flags=re.M)


@pytest.mark.parametrize("fmt", ["tdms", "csv"])
def test_without_a_map_the_fix_then_the_skeleton(tmp_path, short, fmt):
    """No map: exit 2 naming the fix. ``pvtool columns LOG > map.toml`` writes the
    skeleton (every channel with its unit), filled in it identifies the log."""
    cols, expected = short
    if fmt == "tdms":
        path = _tdms(tmp_path / "rig.tdms", cols)
        problem = "columns 't', 'q2', 'P1', 'P2', 'Ps', 'v1', 'v2', 'v3', 'v4', 'v5', channels: " \
                  "missing required columns; found: Zeit, Winkel"
    else:  # a spreadsheet's title line padded with separators
        path = tmp_path / "export.csv"
        path.write_bytes(daq_export(cols, ("Messung 7;;;;;;;;;;",)).encode("cp1252"))
        problem = "header (line 2): field 2 has no column name"
    error = one_error(identify(path)[0])
    assert error.startswith(f"error: {path}: {problem}")
    assert error.endswith(f"map the file's channels to pvtool's signals with --columns "
                          f"map.toml (pvtool columns {path} > map.toml writes one to fill in)")
    listed = pvtool("columns", str(path), cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    for s in COLUMNS:
        assert re.search(rf'^#   "{LAB[s]}" +{UNITS[s]}$', listed.stdout, re.M), listed.stdout
    (tmp_path / "map.toml").write_text(_fill(listed.stdout))
    res, summary = identify(path, "--columns", str(tmp_path / "map.toml"))
    assert_same_model(res, summary, expected)


def test_columns_of_a_file_that_cannot_be_read(tmp_path):
    res = pvtool("columns", str(tmp_path / "missing.tdms"), cwd=tmp_path)
    assert one_error(res) == f"error: {tmp_path / 'missing.tdms'}: file not found"
    assert res.stdout == ""

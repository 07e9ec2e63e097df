"""MATLAB files with variables that are not numeric series (text, cells, structs,
logical scalars, vectors of another length), and time columns of date-times or epoch
seconds (Parquet timestamps, a TDMS time stamp channel, ISO 8601 text, Unix time), on
files written here with h5py, scipy.io, npTDMS and pyarrow (docs/rig-logs.md, "Formats")."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.io
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

from pvtool.errors import InputError
from pvtool.identify.readers import COLUMNS, read_log

N = 60
DT = 0.001
START = pd.Timestamp("2026-03-01T10:00:00")
EPOCH = 1772359200.0  # 2026-03-01T10:00:00 UTC


def si_data(n: int = N) -> dict[str, np.ndarray]:
    k = np.arange(n)
    cols = {"t": k * DT, "q2": 0.1 + 0.05 * np.sin(k / 9.0),
            "P1": 4e6 + 2e5 * np.sin(k / 5.0), "P2": 1.5e6 + 1e5 * np.cos(k / 4.0),
            "Ps": np.full(n, 6.9e6), "Pt": np.full(n, 1e5)}
    for i in range(1, 6):
        cols[f"v{i}"] = np.linspace(0.0, 9.0, n) * i / 5.0
    return cols


def assert_same(log, cols, atol: float = 1e-9) -> None:
    for s in COLUMNS:
        np.testing.assert_allclose(log.data[s], cols[s], rtol=1e-12, atol=atol, err_msg=s)


def error_of(path: Path, **kwargs) -> str:
    with pytest.raises(InputError) as info:
        read_log(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    return message


# --- MATLAB -----------------------------------------------------------------------------


def _variable(f: h5py.File, name: str, data: np.ndarray, cls: str) -> h5py.Dataset:
    d = f.create_dataset(name, data=data)
    d.attrs["MATLAB_class"] = np.bytes_(cls)
    return d


def mat73(path: Path, cols, extra: bool = True) -> Path:
    """A v7.3 file as MATLAB writes it: vectors 1xN, a char variable as uint16 code
    units (Nx1), a cell (references), a struct (a group), a logical scalar, a scalar,
    a 3-vector, an empty array and a string object."""
    with h5py.File(path, "w", userblock_size=512) as f:
        for s, v in cols.items():
            _variable(f, s, v[None, :], "double")
        if extra:
            _variable(f, "operator", np.array([ord(c) for c in "Müller"], np.uint16)[:, None],
                      "char")
            _variable(f, "payload_kg", np.array([[25.0]]), "double")
            _variable(f, "calibrated", np.array([[1]], np.uint8), "logical")
            _variable(f, "calib", np.array([[1.0, 2.0, 3.0]]), "double")
            cell = f.create_dataset("notes", shape=(1, 2), dtype=h5py.ref_dtype)
            cell.attrs["MATLAB_class"] = np.bytes_("cell")
            f.create_group("setup").attrs["MATLAB_class"] = np.bytes_("struct")
            empty = _variable(f, "spare", np.array([0, 0], np.uint64), "double")
            empty.attrs["MATLAB_empty"] = np.uint8(1)
            label = _variable(f, "label", np.array([[3707764736, 2, 1, 1, 1, 1]], np.uint32),
                              "string")  # a MATLAB string object
            label.attrs["MATLAB_object_decode"] = np.int32(3)
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Sun Mar  1 2026 "
                 b"HDF5 schema 1.00 .".ljust(116))
    return path


def test_mat73_text_and_other_variables_are_metadata(tmp_path):
    cols = si_data()
    log = read_log(mat73(tmp_path / "log.mat", cols))
    assert_same(log, cols)
    assert log.metadata["operator"] == "Müller" and log.payload_kg == 25.0
    assert log.metadata["calibrated"] == "1"
    (note,) = [n for n in log.notices if n.startswith("variables that are not channels")]
    assert "'calibrated', 'operator', 'payload_kg' read as metadata" in note  # h5py's order
    for skipped in ("'calib' (3 samples; the series have 60)", "'notes' (cell)",
                    "'setup' (struct)", "'spare' (empty)", "'label' (string)"):
        assert skipped in note


def test_mat_v5_text_and_other_variables_are_metadata(tmp_path):
    cols = si_data()
    path = tmp_path / "log.mat"
    scipy.io.savemat(path, {**cols, "operator": "Müller", "calibrated": True,
                            "notes": np.array([["a"], [1]], dtype=object),
                            "setup": {"gain": 2.0}, "calib": np.array([1.0, 2.0, 3.0]),
                            "grid": np.ones((3, 3))})
    log = read_log(path)
    assert_same(log, cols)
    assert log.metadata["operator"] == "Müller" and log.metadata["calibrated"] == "1"
    (note,) = [n for n in log.notices if n.startswith("variables that are not channels")]
    for skipped in ("'calib' (3 samples; the series have 60)", "'notes' (cell)",
                    "'setup' (struct)", "'grid' (3x3 matrix)"):
        assert skipped in note


def test_mat_signal_of_another_length_is_still_an_error(tmp_path):
    """A pvtool signal (or a mapped channel) of another length is not skipped: its length
    is the error."""
    cols = si_data()
    path = tmp_path / "log.mat"
    scipy.io.savemat(path, {**cols, "P2": cols["P2"][:30]})
    assert "column 'P2': 30 samples but channel" in error_of(path)
    (tmp_path / "columns.toml").write_text(
        "[columns]\nP2 = { channel = \"Druck\" }\n")
    scipy.io.savemat(path, {**{k: v for k, v in cols.items() if k != "P2"},
                            "Druck": cols["P2"][:30]})
    assert "column 'Druck' (P2): 30 samples but channel" in error_of(path)


# --- time columns -----------------------------------------------------------------------


def parquet(path: Path, cols, t: pa.Array) -> Path:
    arrays = [t] + [pa.array(cols[s]) for s in COLUMNS[1:]]
    pq.write_table(pa.Table.from_arrays(arrays, names=list(COLUMNS)), path)
    return path


@pytest.mark.parametrize(("unit", "tz"), [("ns", None), ("us", None), ("ms", "UTC"),
                                          ("us", "Europe/Berlin")])
def test_parquet_timestamps(tmp_path, unit, tz):
    cols = si_data()
    stamps = (START + pd.to_timedelta(cols["t"], unit="s")).to_numpy(f"datetime64[{unit}]")
    path = parquet(tmp_path / "log.parquet", cols, pa.array(stamps, pa.timestamp(unit, tz)))
    log = read_log(path)
    assert_same(log, cols)
    assert ("column 't': date-times (first 2026-03-01T10:00:00.000) read as seconds from "
            "the first sample") in log.notices


def test_parquet_epoch_seconds(tmp_path):
    cols = si_data()
    log = read_log(parquet(tmp_path / "log.parquet", cols, pa.array(EPOCH + cols["t"])))
    assert_same(log, cols, atol=3e-7)  # float64 holds Unix time to 0.24 us
    assert log.data["t"].iloc[0] == 0.0
    assert ("column 't': epoch time stamps (first 1772359200 s, 2026-03-01T10:00:00.000 "
            "UTC) read as time from the first sample") in log.notices


def test_tdms_time_stamp_channel(tmp_path):
    """A TDMS time stamp channel mapped as t (npTDMS writes datetime64 as TDMS time
    stamps)."""
    cols = si_data()
    stamps = (START + pd.to_timedelta(cols["t"], unit="s")).to_numpy("datetime64[us]")
    objects = [RootObject(), GroupObject("Analog"), ChannelObject("Analog", "Time", stamps)]
    objects += [ChannelObject("Analog", s, cols[s]) for s in COLUMNS[1:]]
    path = tmp_path / "log.tdms"
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)
    (tmp_path / "columns.toml").write_text('[columns]\nt = { channel = "Time" }\n')
    log = read_log(path)
    assert_same(log, cols)
    assert ("column 'Time' (t): date-times (first 2026-03-01T10:00:00.000) read as seconds "
            "from the first sample") in log.notices


def csv_log(path: Path, cols, times: list[str], t_name: str = "t") -> Path:
    lines = [",".join([t_name, *COLUMNS[1:]])]
    lines += [",".join([times[r], *(repr(float(cols[s][r])) for s in COLUMNS[1:])])
              for r in range(len(times))]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("form", ["%Y-%m-%dT%H:%M:%S.%f", "%Y-%m-%d %H:%M:%S.%f",
                                  "%Y-%m-%dT%H:%M:%S.%f+01:00"])
def test_csv_iso_8601_times(tmp_path, form):
    cols = si_data()
    times = [(START + pd.Timedelta(seconds=t)).strftime(form) for t in cols["t"]]
    log = read_log(csv_log(tmp_path / "log.csv", cols, times))
    assert_same(log, cols)
    assert (f"column 't': ISO 8601 date-times (first {times[0]}) read as seconds from the "
            "first sample") in log.notices


def test_csv_epoch_seconds_and_milliseconds(tmp_path):
    cols = si_data()
    times = [f"{EPOCH:.0f}.{round(t * 1e6):06d}" for t in cols["t"]]  # to the microsecond
    log = read_log(csv_log(tmp_path / "log.csv", cols, times))
    assert_same(log, cols)  # the digits as written: exact, not float64's 0.24 us
    assert any("epoch time stamps (first 1772359200 s" in n for n in log.notices)
    times = [repr(EPOCH * 1e3 + round(float(t) * 1e3)) for t in cols["t"]]
    log = read_log(csv_log(tmp_path / "log_ms.csv", cols, times, t_name="t[ms]"))
    assert_same(log, cols)
    assert any("epoch time stamps (first 1772359200000 ms" in n for n in log.notices)


def test_times_since_start_are_left_alone(tmp_path):
    cols = si_data()
    cols["t"] = cols["t"] + 3600.0  # an hour into a run: not epoch seconds
    log = read_log(csv_log(tmp_path / "log.csv", cols, [repr(float(t)) for t in cols["t"]]))
    assert_same(log, cols)
    assert not any("epoch" in n or "date-times" in n for n in log.notices)
    ns = (EPOCH * 1e9 + np.round(cols["t"] * 1e9)).astype(np.int64)  # beyond epoch seconds
    log = read_log(parquet(tmp_path / "log.parquet", cols, pa.array(ns)))
    assert log.data["t"].iloc[0] == float(ns[0])
    assert not any("epoch" in n for n in log.notices)


def test_bad_time_stamps(tmp_path):
    """A time column of text that is no date-time names the formats read, not
    --drop-bad-rows; one bad date-time among good ones is a bad row."""
    cols = si_data()
    times = [(START + pd.Timedelta(seconds=t)).strftime("%d.%m.%Y %H:%M:%S") for t in cols["t"]]
    message = error_of(csv_log(tmp_path / "log.csv", cols, times))
    assert "column 't', data row 1 (line 2): time stamps that are neither numbers nor ISO " \
           "8601 date-times (first '01.03.2026 10:00:00')" in message
    assert "drop-bad-rows" not in message
    times = [(START + pd.Timedelta(seconds=t)).isoformat() for t in cols["t"]]
    times[7] = "n/a"
    path = csv_log(tmp_path / "log.csv", cols, times)
    assert "column 't', data row 8 (line 9): 1 missing or non-numeric value" in error_of(path)
    log = read_log(path, drop_bad_rows=True)
    assert len(log.data) == N - 1


def test_a_column_of_text_everywhere_is_not_a_bad_row_matter(tmp_path):
    cols = si_data()
    path = csv_log(tmp_path / "log.csv", cols, [repr(float(t)) for t in cols["t"]])
    text = path.read_text().splitlines()
    rows = [",".join(["high" if j == 2 else f for j, f in enumerate(line.split(","))])
            for line in text[1:]]
    path.write_text("\n".join([text[0], *rows]) + "\n")
    message = error_of(path)
    assert "every row is bad: map the right channel (--columns map.toml)" in message
    assert "drop-bad-rows" not in message

"""Readers of binary rig logs (docs/rig-logs.md, "Formats"): MATLAB v5 (vectors and the ControlDesk
struct), MATLAB v7.3, TDMS, MDF4 and Parquet, on small files written here with the same
libraries, including bad inputs (missing channel, wrong type, empty group, truncated
file) and channels at different rates."""

from __future__ import annotations

import gc
import importlib
from pathlib import Path

import asammdf
import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.io
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

from pvtool.errors import InputError
from pvtool.identify.readers import COLUMNS, read_log
from pvtool.identify.readers import extras as extras_module

N = 80
DT = 0.001


def si_data(n: int = N) -> dict[str, np.ndarray]:
    k = np.arange(n)
    cols = {"t": k * DT, "q2": 0.1 + 0.05 * np.sin(k / 9.0),
            "P1": 4e6 + 2e5 * np.sin(k / 5.0), "P2": 1.5e6 + 1e5 * np.cos(k / 4.0),
            "Ps": np.full(n, 6.9e6), "Pt": np.full(n, 1e5)}
    for i in range(1, 6):
        cols[f"v{i}"] = np.linspace(0.0, 9.0, n) * i / 5.0
    return cols


def in_unit(signal: str, values: np.ndarray) -> tuple[np.ndarray, str]:
    """The values in the unit a DAQ would use (bar, deg, V, s)."""
    if signal.startswith("P"):
        return values / 1e5, "bar"
    if signal == "q2":
        return np.degrees(values), "deg"
    return values, "s" if signal == "t" else "V"


def assert_same(log, cols, rows=slice(None)) -> None:
    for s in COLUMNS:
        np.testing.assert_allclose(log.data[s], cols[s][rows], rtol=1e-12, atol=1e-9,
                                   err_msg=s)


def error_of(path: Path) -> str:
    with pytest.raises(InputError) as info:
        read_log(path)
    message = str(info.value)
    assert "\n" not in message and path.name in message
    return message


def truncated(path: Path, keep: float = 0.5) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])
    return path


# --- MATLAB v5 --------------------------------------------------------------------------


def test_mat_vectors(tmp_path):
    cols = si_data()
    path = tmp_path / "log.mat"
    scipy.io.savemat(path, {**{s: v[:, None] for s, v in cols.items()},  # Nx1 vectors
                            "payload_kg": 25.0, "operator": "A. Lab"})
    log = read_log(path)
    assert_same(log, cols)
    assert log.payload_kg == 25.0 and log.metadata["operator"] == "A. Lab"


def controldesk(path: Path, cols, units: bool = True, y_data=None) -> Path:
    signals = [s for s in COLUMNS if s != "t"]
    Y = np.zeros((1, len(signals)), dtype=[("Name", "O"), ("Data", "O"), ("Unit", "O")])
    for j, s in enumerate(signals):
        values, unit = in_unit(s, cols[s])
        Y[0, j] = (f"Model Root/{s}", values if y_data is None else y_data, unit if units
                   else "")
    X = np.zeros((1, 1), dtype=[("Name", "O"), ("Data", "O")])
    X[0, 0] = ("Time", cols["t"])
    scipy.io.savemat(path, {"rec_0001": {"X": X, "Y": Y}})
    return path


def cd_map(tmp_path: Path) -> None:
    lines = ["[columns]", 't = { channel = "Time" }']
    lines += [f'{s} = {{ channel = "Model Root/{s}" }}' for s in COLUMNS if s != "t"]
    (tmp_path / "columns.toml").write_text("\n".join(lines) + "\n")


def test_mat_controldesk_struct_with_units(tmp_path):
    cols = si_data()
    path = controldesk(tmp_path / "cd.mat", cols)
    cd_map(tmp_path)
    assert_same(read_log(path), cols)


def test_mat_controldesk_missing_channel_lists_the_channels(tmp_path):
    path = controldesk(tmp_path / "cd.mat", si_data())
    cd_map(tmp_path)
    (tmp_path / "columns.toml").write_text((tmp_path / "columns.toml").read_text()
                                           .replace("Model Root/P2", "Model Root/P_rod"))
    message = error_of(path)
    assert "columns.P2" in message and "'Model Root/P_rod' not in the file" in message
    assert "'Time', 'Model Root/q2'" in message


def test_mat_wrong_type(tmp_path):
    cols = si_data()
    path = tmp_path / "log.mat"
    scipy.io.savemat(path, {**cols, "P1": "not a vector"})  # P1 a string: no channel
    assert "missing required column" in error_of(path) and "P1" in error_of(path)
    path = controldesk(tmp_path / "cd.mat", cols, y_data=np.array(["a", "b", "c"]))
    cd_map(tmp_path)
    assert "not a numeric channel" in error_of(path)


def test_mat_truncated_and_empty(tmp_path):
    path = tmp_path / "log.mat"
    scipy.io.savemat(path, si_data())
    assert "cannot read the MATLAB file" in error_of(truncated(path))
    path = tmp_path / "none.mat"
    scipy.io.savemat(path, {"title": "no data"})
    assert "no channels" in error_of(path)


# --- MATLAB v7.3 (HDF5) -----------------------------------------------------------------


def mat73(path: Path, cols) -> Path:
    with h5py.File(path, "w", userblock_size=512) as f:
        for s, v in cols.items():
            f.create_dataset(s, data=v[None, :])  # MATLAB writes vectors as 1xN
            f[s].attrs["MATLAB_class"] = np.bytes_("double")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Wed Dec 16 2026 "
                 b"HDF5 schema 1.00 .".ljust(116))
    return path


def test_mat73_vectors(tmp_path):
    cols = si_data()
    assert_same(read_log(mat73(tmp_path / "log.mat", cols)), cols)


def test_mat73_truncated(tmp_path):
    path = truncated(mat73(tmp_path / "log.mat", si_data()))
    assert "cannot read the MATLAB file" in error_of(path)


# --- TDMS -------------------------------------------------------------------------------


def tdms(path: Path, cols, rates: dict[str, int] | None = None, groups=("Analog",),
         text: str | None = None) -> Path:
    """Channels with units and waveform timing; ``rates``: decimation per signal;
    ``text``: a signal written as a string channel."""
    rates = rates or {}
    objects = [RootObject(properties={"payload_kg": 10.0, "operator": "B"})]
    objects += [GroupObject(g) for g in groups]
    for s in COLUMNS:
        if s == "t":
            continue
        step = rates.get(s, 1)
        values, unit = in_unit(s, cols[s][::step])
        values = np.array(["high"] * values.size) if s == text else values
        objects.append(ChannelObject(groups[0], f"CH_{s}", values, properties={
            "unit_string": unit, "wf_increment": DT * step, "wf_start_offset": 0.0}))
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)
    return path


def tdms_map(tmp_path: Path) -> None:
    lines = ["[columns]"] + [f'{s} = {{ channel = "CH_{s}" }}' for s in COLUMNS if s != "t"]
    (tmp_path / "columns.toml").write_text("\n".join(lines) + "\n")


def test_tdms_units_from_properties_and_waveform_time(tmp_path):
    cols = si_data()
    tdms_map(tmp_path)
    log = read_log(tdms(tmp_path / "log.tdms", cols))
    assert_same(log, cols)
    assert log.payload_kg == 10.0 and log.metadata["operator"] == "B"


def test_tdms_channels_at_different_rates_resampled(tmp_path):
    cols = si_data(81)
    cols["Ps"] = 6.9e6 + 1e3 * np.arange(81)  # linear: interpolation is exact
    cols["Pt"] = np.full(81, 1e5)
    tdms_map(tmp_path)
    log = read_log(tdms(tmp_path / "log.tdms", cols, rates={"Ps": 4, "Pt": 8}))
    assert_same(log, cols)
    note = next(n for n in log.notices if "resampled" in n)
    assert "fastest common time base, 1 ms (1000 Hz)" in note
    assert "'CH_Ps' (250 Hz)" in note and "'CH_Pt' (125 Hz)" in note


def test_tdms_empty_group_missing_channel_wrong_type(tmp_path):
    path = tdms(tmp_path / "empty.tdms", si_data(), groups=("Analog", "Spare"))
    tdms_map(tmp_path)
    (tmp_path / "columns.toml").write_text((tmp_path / "columns.toml").read_text()
                                           .replace("CH_P2", "CH_Prod"))
    message = error_of(path)
    assert "columns.P2" in message and "'CH_P2'" in message  # listed among the channels
    with TdmsWriter(tmp_path / "nothing.tdms") as writer:
        writer.write_segment([RootObject(), GroupObject("Spare")])
    assert "no channels" in error_of(tmp_path / "nothing.tdms")
    tdms_map(tmp_path)
    path = tdms(tmp_path / "text.tdms", si_data(), text="P1")
    assert "'CH_P1' (P1)" in error_of(path) and "not a numeric channel" in error_of(path)


def test_tdms_truncated(tmp_path):
    tdms_map(tmp_path)
    for keep in (0.3, 0.9):
        path = truncated(tdms(tmp_path / "log.tdms", si_data()), keep=keep)
        assert "truncated TDMS file: its last segment has less data" in error_of(path)


# --- MDF4 -------------------------------------------------------------------------------


def mdf(path: Path, cols, slow: tuple[str, ...] = ()) -> Path:
    out = asammdf.MDF(version="4.10")
    fast, slower = [], []
    for s in COLUMNS:
        if s == "t":
            continue
        values, unit = in_unit(s, cols[s])
        step = 5 if s in slow else 1
        sig = asammdf.Signal(samples=values[::step], timestamps=cols["t"][::step],
                             name=f"Boom.{s}", unit=unit)
        (slower if s in slow else fast).append(sig)
    out.append(fast)
    if slower:
        out.append(slower)
    out.save(path, overwrite=True)
    return path


def mdf_map(tmp_path: Path) -> None:
    lines = ["[columns]"] + [f'{s} = {{ channel = "Boom.{s}" }}' for s in COLUMNS if s != "t"]
    (tmp_path / "columns.toml").write_text("\n".join(lines) + "\n")


def test_mdf_units_and_two_rates(tmp_path):
    cols = si_data(81)
    cols["Ps"] = 6.9e6 - 2e3 * np.arange(81)
    mdf_map(tmp_path)
    log = read_log(mdf(tmp_path / "log.mf4", cols, slow=("Ps", "Pt")))
    assert_same(log, cols)
    assert any("'Boom.Ps' (200 Hz)" in n for n in log.notices)


# asammdf's MDF4.__del__ fails on the half-opened truncated file (its own clean-up, after
# pvtool has reported the error): not pvtool's to fix.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_mdf_missing_channel_and_truncated(tmp_path):
    path = mdf(tmp_path / "log.mf4", si_data())
    message = error_of(path)  # no map: pvtool's names are not there
    assert "missing required columns" in message and "Boom.P1" in message
    mdf_map(tmp_path)
    assert_same(read_log(path), si_data())
    assert "cannot read the MDF4 file" in error_of(truncated(path, keep=0.4))
    gc.collect()  # asammdf's failing clean-up here, where the warning is filtered


# --- Parquet ----------------------------------------------------------------------------


def parquet(path: Path, cols, types=None) -> Path:
    fields, arrays = [], []
    for s in COLUMNS:
        values, unit = in_unit(s, cols[s])
        typ = (types or {}).get(s, pa.float64())
        fields.append(pa.field(s, typ, metadata={"unit": unit}))
        arrays.append(pa.array(values.astype(str) if typ == pa.string() else values, typ))
    schema = pa.schema(fields, metadata={"payload_kg": "5", "rig": "B"})
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), path)
    return path


def test_parquet_with_field_units(tmp_path):
    cols = si_data()
    log = read_log(parquet(tmp_path / "log.parquet", cols))
    assert_same(log, cols)
    assert log.payload_kg == 5.0 and log.metadata["rig"] == "B"


def test_parquet_wrong_type_missing_channel_truncated(tmp_path):
    cols = si_data()
    path = parquet(tmp_path / "text.parquet", cols, types={"v3": pa.string()})
    assert_same(read_log(path), cols)  # numbers as text still read
    table = pq.read_table(path).drop_columns(["P2"])
    pq.write_table(table, tmp_path / "no_p2.parquet")
    assert "missing required column" in error_of(tmp_path / "no_p2.parquet")
    table = pq.read_table(path).set_column(2, "P1", pa.array(["high"] * N))
    pq.write_table(table, tmp_path / "bad.parquet")
    assert "column 'P1', data rows 1-80: 80 missing or non-numeric values" in error_of(
        tmp_path / "bad.parquet")
    assert "cannot read the Parquet file" in error_of(truncated(parquet(
        tmp_path / "cut.parquet", cols)))


# --- missing extras ---------------------------------------------------------------------


@pytest.mark.parametrize(("module", "write", "extra"), [
    ("nptdms", lambda p: tdms(p / "a.tdms", si_data()), "tdms"),
    ("asammdf", lambda p: mdf(p / "a.mf4", si_data()), "mdf"),
    ("pyarrow.parquet", lambda p: parquet(p / "a.parquet", si_data()), "parquet"),
    ("h5py", lambda p: mat73(p / "a.mat", si_data()), "mat73"),
])
def test_missing_extra_names_the_install_command(tmp_path, monkeypatch, module, write, extra):
    path = write(tmp_path)
    real = importlib.import_module

    def without(name, *args, **kwargs):
        if name == module:
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(extras_module.importlib, "import_module", without)
    message = error_of(path)
    assert f"pip install 'pvtool[{extra}]'" in message

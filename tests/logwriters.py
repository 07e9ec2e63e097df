"""Rig logs written with the format libraries themselves (csv text, scipy.io, h5py,
npTDMS, asammdf, pyarrow), each channel in the unit it is labelled with, for the tests
that run them through the real command line."""

from __future__ import annotations

from pathlib import Path

import asammdf
import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import scipy.io
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

from pvtool.identify.readers import COLUMNS
from pvtool.identify.readers.units import COLUMN_QUANTITIES, UNIT_FACTORS
from pvtool.tomlfile import toml_string

FORMATS = ("csv", "mat", "mat73", "tdms", "mdf", "parquet")
SUFFIX = {"csv": ".csv", "mat": ".mat", "mat73": ".mat", "tdms": ".tdms", "mdf": ".mf4",
          "parquet": ".parquet"}
#: The SI unit each signal is written in unless the test names another.
DEFAULT_UNITS = {"t": "s", "q2": "rad", "P1": "bar", "P2": "bar", "Ps": "bar", "Pt": "bar",
                 **{f"v{i}": "V" for i in range(1, 6)}}


def channel_name(fmt: str, signal: str, unit: str) -> str:
    """The name of a signal's channel in a file of ``fmt`` (text logs: ``P1[bar]``)."""
    return f"{signal}[{unit}]" if fmt == "csv" else signal


def write_log(fmt: str, folder: Path, values: dict[str, np.ndarray], labels: dict[str, str],
              payload: float | None = 25.0, times: dict[str, np.ndarray] | None = None,
              name: str = "log") -> Path:
    """The log of ``values`` (per signal, already in the unit it is labelled with) and
    ``labels`` (the unit of each signal as the file states it: header, channel property,
    field metadata, or the channel map beside a MATLAB file); ``times``: per signal its
    own time stamps, s (TDMS: a waveform increment, MDF4: time stamps), the others on
    ``values["t"]``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}{SUFFIX[fmt]}"
    times = times or {}
    if fmt == "csv":
        lines = [] if payload is None else [f"# payload_kg = {payload:g}"]
        lines.append(",".join(channel_name(fmt, s, labels[s]) for s in COLUMNS))
        body = np.column_stack([values[s] for s in COLUMNS])
        lines += [",".join(repr(float(x)) for x in row) for row in body]
        path.write_text("\n".join(lines) + "\n")
    elif fmt in ("mat", "mat73"):
        extra = {} if payload is None else {"payload_kg": payload}
        if fmt == "mat":
            scipy.io.savemat(path, {**{s: values[s][:, None] for s in COLUMNS}, **extra})
        else:
            _mat73(path, {**{s: values[s] for s in COLUMNS}, **extra})
        (folder / "columns.toml").write_text("[columns]\n" + "".join(
            f"{s} = {{ channel = {toml_string(s)}, unit = {toml_string(labels[s])} }}\n"
            for s in COLUMNS))
    elif fmt == "tdms":
        _tdms(path, values, labels, payload, times)
    elif fmt == "mdf":
        _mdf(path, values, labels, times)
    else:
        fields = [pa.field(s, pa.float64(), metadata={"unit": labels[s]}) for s in COLUMNS]
        meta = {} if payload is None else {"payload_kg": f"{payload:g}"}
        pq.write_table(pa.Table.from_arrays([pa.array(values[s]) for s in COLUMNS],
                                            schema=pa.schema(fields, metadata=meta)), path)
    return path


def in_units(cols: dict[str, np.ndarray], units: dict[str, str]) -> dict[str, np.ndarray]:
    """SI ``cols`` in ``units`` (per signal)."""
    return {s: v / UNIT_FACTORS[COLUMN_QUANTITIES[s]][units[s]] for s, v in cols.items()}


def _mat73(path: Path, variables: dict[str, object]) -> None:
    with h5py.File(path, "w", userblock_size=512) as f:
        for s, v in variables.items():
            f.create_dataset(s, data=np.atleast_1d(np.asarray(v, dtype=float))[None, :])
            f[s].attrs["MATLAB_class"] = np.bytes_("double")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116))


def _tdms(path: Path, values, labels, payload, times) -> None:
    root = RootObject(properties={} if payload is None else {"payload_kg": payload})
    objects = [root, GroupObject("Analog")]
    for s in COLUMNS[1:]:
        ts = times.get(s, values["t"])
        objects.append(ChannelObject("Analog", s, values[s], properties={
            "unit_string": labels[s], "wf_increment": float(np.median(np.diff(ts))),
            "wf_start_offset": float(ts[0])}))
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)


def _mdf(path: Path, values, labels, times) -> None:
    out = asammdf.MDF(version="4.10")
    groups: dict[int, list] = {}
    for s in COLUMNS[1:]:
        ts = times.get(s, values["t"])
        groups.setdefault(ts.size, []).append(asammdf.Signal(
            samples=np.asarray(values[s], dtype=float), timestamps=np.asarray(ts),
            name=s, unit=labels[s]))
    for signals in groups.values():
        out.append(signals)
    out.save(path, overwrite=True)

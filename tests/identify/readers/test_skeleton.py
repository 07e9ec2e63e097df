"""The channel map skeleton of ``pvtool columns`` (docs/rig-logs.md, "Channel maps"): it
lists every channel of a log with the unit the file gives, one entry per pvtool signal to
fill in, and once filled in (here by the test, line by line) it is a channel map that
reads the log to the right numbers. Files written with npTDMS, asammdf, pyarrow and by
hand (a German DAQ export in cp1252 with title lines)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import asammdf
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

from pvtool.errors import InputError
from pvtool.identify.readers import COLUMNS, ReadOptions, read_log
from pvtool.identify.readers.channelmap import load_channel_map
from pvtool.identify.readers.skeleton import list_channels, skeleton_toml
from pvtool.tomlfile import toml_string

N = 50
DT = 0.001
LAB = {"t": "Zeit", "q2": "Winkel", "P1": 'Druck "Kopf"', "P2": "Druck\\Stange",
       "Ps": "P_Versorgung", "Pt": "P_Tank", **{f"v{i}": f"U_V{i}" for i in range(1, 6)}}
UNITS = {"t": "s", "q2": "deg", "P1": "bar", "P2": "bar", "Ps": "bar", "Pt": "bar",
         **{f"v{i}": "V" for i in range(1, 6)}}
FACTOR = {"s": 1.0, "deg": np.pi / 180, "bar": 1e5, "V": 1.0}
ENTRY = re.compile(r'^(?:# )?(\w+)\s*= \{ channel = "" \}')


def si_data() -> dict[str, np.ndarray]:
    k = np.arange(N)
    cols = {"t": k * DT, "q2": 0.1 + 0.05 * np.sin(k / 9.0),
            "P1": 4e6 + 2e5 * np.sin(k / 5.0), "P2": 1.5e6 + 1e5 * np.cos(k / 4.0),
            "Ps": np.full(N, 6.9e6), "Pt": np.full(N, 1e5)}
    for i in range(1, 6):
        cols[f"v{i}"] = np.round(np.linspace(0.0, 9.0, N) * i / 5.0, 3)
    return cols


def raw(cols, s: str) -> np.ndarray:
    return cols[s] / FACTOR[UNITS[s]]


def fill(skeleton: str, channels: dict[str, str]) -> str:
    """The skeleton with ``channels`` (signal -> channel) filled in, as a user edits it."""
    lines = []
    for line in skeleton.splitlines():
        match = ENTRY.match(line)
        if match and match.group(1) in channels:
            signal = match.group(1)
            line = f"{signal} = {{ channel = {toml_string(channels[signal])} }}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def read_with_skeleton(path: Path, channels: dict[str, str]):
    """Write the skeleton of ``path``, fill it in, read the log with it."""
    text = skeleton_toml(list_channels(path))
    tomllib.loads(text)  # valid TOML as written
    given = path.parent / "map.toml"
    given.write_text(fill(text, channels))
    load_channel_map(given)
    return text, read_log(path, options=ReadOptions(columns=given))


def assert_same(log, cols) -> None:
    for s in COLUMNS:
        np.testing.assert_allclose(log.data[s], cols[s], rtol=1e-12, atol=1e-9, err_msg=s)


def test_tdms_with_waveform_time(tmp_path):
    cols = si_data()
    objects = [RootObject(), GroupObject("Analog")]
    objects += [ChannelObject("Analog", LAB[s], raw(cols, s), properties={
        "unit_string": UNITS[s], "wf_increment": DT, "wf_start_offset": 0.0})
        for s in COLUMNS if s != "t"]
    path = tmp_path / "rig.tdms"
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)
    text, log = read_with_skeleton(path, {s: LAB[s] for s in COLUMNS if s != "t"})
    assert_same(log, cols)
    assert "# Channel map of rig.tdms (TDMS), written by pvtool columns." in text
    assert '#   "Druck \\"Kopf\\""  bar\n#   "Druck\\\\Stange"   bar\n' in text
    assert re.search(r'^# t  = \{ channel = "" \} +# leave out: the time of the channels\' '
                     r"own time axes$", text, re.M)
    assert re.search(r'^q2 = \{ channel = "" \} +# boom joint angle', text, re.M)
    assert re.search(r'^# Pt = \{ channel = "" \} +# tank pressure', text, re.M)
    assert "[format]" not in text


def test_mdf_channels_and_units(tmp_path):
    cols = si_data()
    out = asammdf.MDF(version="4.10")
    out.append([asammdf.Signal(samples=raw(cols, s), timestamps=cols["t"], name=f"Boom.{s}",
                               unit=UNITS[s]) for s in COLUMNS if s != "t"])
    path = tmp_path / "rig.mf4"
    out.save(path, overwrite=True)
    text, log = read_with_skeleton(path, {s: f"Boom.{s}" for s in COLUMNS if s != "t"})
    assert_same(log, cols)
    assert re.search(r'^#   "Boom.q2" +deg$', text, re.M)


def test_german_export_with_title_lines(tmp_path):
    """cp1252, ``;`` and decimal commas, title lines padded with separators (as a
    spreadsheet exports them) and a units row: the skeleton finds the header under the
    titles and says what it detected."""
    cols = si_data()
    lines = ["Prüfstand B;;;;;;;;;;", "Bediener;Müller;;;;;;;;;", "",
             ";".join(LAB[s] for s in COLUMNS), ";".join(UNITS[s] for s in COLUMNS)]
    lines += [";".join(repr(float(raw(cols, s)[r])).replace(".", ",") for s in COLUMNS)
              for r in range(N)]
    path = tmp_path / "export.csv"
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode("cp1252"))
    listing = list_channels(path)
    assert listing.found.names == [LAB[s] for s in COLUMNS]
    assert any("skipped 2 title lines before the header (line 4)" in n
               for n in listing.notices)
    text, log = read_with_skeleton(path, LAB)
    assert_same(log, cols)
    assert re.search(r'^#   "Winkel" +deg$', text, re.M)
    assert ('# [format]\n# separator = ";"\n# decimal = ","\n# encoding = "cp1252"\n'
            in text)
    given = tmp_path / "map.toml"
    given.write_text(fill(text, LAB).replace("# [format]\n# separator", "[format]\nseparator")
                     .replace('# decimal', 'decimal').replace("# encoding", "encoding"))
    assert load_channel_map(given).encoding == "cp1252"
    assert_same(read_log(path, options=ReadOptions(columns=given)), cols)


def test_named_channels_are_filled_in(tmp_path):
    """A Parquet file with pvtool's names: the skeleton is a working map as written."""
    cols = si_data()
    fields = [pa.field(s, pa.float64(), metadata={"unit": UNITS[s]}) for s in COLUMNS]
    path = tmp_path / "log.parquet"
    pq.write_table(pa.Table.from_arrays([pa.array(raw(cols, s)) for s in COLUMNS],
                                        schema=pa.schema(fields)), path)
    text, log = read_with_skeleton(path, {})
    assert_same(log, cols)
    assert re.search(r'^Pt = \{ channel = "Pt" \}', text, re.M)


def test_a_skeleton_not_filled_in_names_the_key(tmp_path):
    path = tmp_path / "export.csv"
    path.write_text(";".join(LAB[s] for s in COLUMNS) + "\n" + "0;" * 10 + "0\n")
    given = tmp_path / "map.toml"
    given.write_text(skeleton_toml(list_channels(path)))
    with pytest.raises(InputError, match=r"map.toml: columns.t.channel is empty: give the "
                                         r"channel of the log that holds t"):
        load_channel_map(given)

"""Rig logs as data acquisition systems write them (docs/rig-logs.md): text dialects,
channel maps, units rows, title lines, UTF-16, and the sensor tolerance at vacuum. Each
variant is written from the same SI data and must read to the same numbers."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from pvtool.errors import InputError
from pvtool.identify.estimation.preprocess import prepare
from pvtool.identify.readers import COLUMNS, ReadOptions, read_log
from pvtool.identify.settings import IdentifySettings
from pvtool.model.params import Rig

N = 60
DT = 0.002
DAQ = {"t": "Zeit", "q2": "BoomAngle", "P1": "Boom_P_head", "P2": "Boom_P_rod",
       "Ps": "P_supply", **{f"v{i}": f"U_CV{i}" for i in range(1, 6)}}
UNITS = {"t": "s", "q2": "deg", "P1": "bar", "P2": "bar", "Ps": "bar", "Pt": "bar",
         **{f"v{i}": "V" for i in range(1, 6)}}
FACTOR = {"s": 1.0, "deg": np.pi / 180, "bar": 1e5, "V": 1.0}


def si_data(n: int = N) -> dict[str, np.ndarray]:
    k = np.arange(n)
    cols = {"t": k * DT, "q2": 0.1 + 0.05 * np.sin(k / 9.0),
            "P1": 4e6 + 2e5 * np.sin(k / 5.0), "P2": 1.5e6 + 1e5 * np.cos(k / 4.0),
            "Ps": np.full(n, 6.9e6), "Pt": np.full(n, 1e5)}
    for i in range(1, 6):
        cols[f"v{i}"] = np.round(np.linspace(0.0, 9.0, n) * i / 5.0, 3)
    return cols


def text_log(cols: dict[str, np.ndarray], names: dict[str, str], sep: str = ",",
             decimal: str = ".", units_row: bool = False, titles: tuple[str, ...] = (),
             quoted: bool = False) -> str:
    """The log as text: each signal in UNITS' unit, named ``names[signal]``."""
    order = [s for s in COLUMNS if s in names]
    lines = [*titles, sep.join(names[s] for s in order)]
    if units_row:
        lines.append(sep.join(UNITS[s] for s in order))
    for r in range(len(cols["t"])):
        fields = []
        for s in order:
            text = repr(float(cols[s][r] / FACTOR[UNITS[s]]))
            text = text.replace(".", decimal)
            fields.append(f'"{text}"' if quoted else text)
        lines.append(sep.join(fields))
    return "\n".join(lines) + "\n"


def assert_same(log, cols: dict[str, np.ndarray]) -> None:
    for s in COLUMNS:
        np.testing.assert_allclose(log.data[s], cols[s], rtol=1e-12, atol=1e-9, err_msg=s)


BRACKETED = {s: f"{s}[{UNITS[s]}]" for s in COLUMNS}


# --- text dialects ----------------------------------------------------------------------


@pytest.mark.parametrize(("sep", "decimal"), [(",", "."), (";", "."), (";", ","),
                                              ("\t", "."), ("\t", ",")])
@pytest.mark.parametrize("quoted", [False, True])
def test_separators_and_decimal_marks_detected(tmp_path, sep, decimal, quoted):
    cols = si_data()
    path = tmp_path / "log.csv"
    path.write_text(text_log(cols, BRACKETED, sep, decimal, quoted=quoted), encoding="utf-8")
    assert_same(read_log(path), cols)


def test_bom_crlf_and_units_row(tmp_path):
    cols = si_data()
    text = text_log(cols, {s: s for s in COLUMNS}, ";", ",", units_row=True)
    path = tmp_path / "log.csv"
    path.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode("utf-8"))
    log = read_log(path)
    assert_same(log, cols)
    assert len(log.data) == N  # the units row is not a data row


def test_units_row_with_drop_bad_rows_is_read_as_units(tmp_path):
    """The units row is read as units, not dropped as a bad row (which would read bar as
    Pa)."""
    cols = si_data()
    path = tmp_path / "log.csv"
    path.write_text(text_log(cols, {s: s for s in COLUMNS}, units_row=True))
    log = read_log(path, drop_bad_rows=True)
    assert_same(log, cols)
    assert not any("dropped" in n for n in log.notices)


def test_units_row_messages_count_rows_after_it(tmp_path):
    cols = si_data()
    lines = text_log(cols, {s: s for s in COLUMNS}, units_row=True).split("\n")
    lines[2 + 4] = lines[2 + 4].replace(lines[2 + 4].split(",")[2], "x", 1)  # data row 5
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines))
    with pytest.raises(InputError, match=r"column 'P1', data row 5 \(line 7\)"):
        read_log(path)


def test_units_row_conflicting_with_the_name(tmp_path):
    cols = si_data()
    names = {s: s for s in COLUMNS} | {"P1": "P1[kPa]"}
    path = tmp_path / "log.csv"
    path.write_text(text_log(cols, names, units_row=True))
    with pytest.raises(InputError, match=r"log\.csv: column 'P1\[kPa\]'.*'bar' in the units "
                                         r"row \(line 2\)"):
        read_log(path)


def test_unknown_unit_in_units_row(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text(text_log(si_data(), {s: s for s in COLUMNS}, units_row=True)
                    .replace(",deg,", ",grad,", 1))
    with pytest.raises(InputError, match=r"column 'q2'.*units row \(line 2\).*'grad'"):
        read_log(path)


def test_options_override_detection(tmp_path):
    cols = si_data()
    path = tmp_path / "log.txt"
    path.write_text(text_log(cols, BRACKETED, ";", ","))
    assert_same(read_log(path, options=ReadOptions(separator=";", decimal=",")), cols)
    with pytest.raises(InputError, match=r"log\.txt: column .*header \(line 1\)"):
        read_log(path, options=ReadOptions(separator="\t"))
    with pytest.raises(InputError, match="cannot both be ','"):
        read_log(path, options=ReadOptions(separator=",", decimal=","))


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_utf16_is_read(tmp_path, encoding):
    """A UTF-16 log is read as text, not refused as "binary data (NUL byte)"."""
    cols = si_data()
    path = tmp_path / "log.csv"
    path.write_bytes(text_log(cols, BRACKETED, "\t").encode(encoding))
    log = read_log(path)
    assert_same(log, cols)
    label = {"utf-16": "UTF-16 LE", "utf-16-le": "UTF-16 LE", "utf-16-be": "UTF-16 BE"}
    assert f"read as {label[encoding]} text" in log.notices


# --- channel maps -----------------------------------------------------------------------


MAP = """[columns]
t  = { channel = "Zeit", unit = "s" }
q2 = { channel = "BoomAngle", unit = "deg" }
P1 = { channel = "Boom_P_head", unit = "bar" }
P2 = { channel = "Boom_P_rod", unit = "bar" }
Ps = { channel = "P_supply", unit = "bar" }
Pt = { value = 1.0e5 }
""" + "".join(f'v{i} = {{ channel = "U_CV{i}", unit = "V" }}\n' for i in range(1, 6))


def daq_log(tmp_path: Path, cols=None, **kw) -> Path:
    cols = si_data() if cols is None else cols
    path = tmp_path / "daq.csv"
    path.write_text(text_log(cols, DAQ, ";", ",", **kw), encoding="utf-8")
    return path


def test_channel_map_beside_the_log(tmp_path):
    cols = si_data()
    path = daq_log(tmp_path, titles=("Messung 12; Pruefstand B", "Datum: 3.4.2026"))
    (tmp_path / "columns.toml").write_text(MAP)
    log = read_log(path)
    assert_same(log, cols)
    assert any("skipped 2 title lines" in n for n in log.notices)
    assert log.extra_columns == ()


def test_channel_map_given_with_units_row_scale_and_offset(tmp_path):
    cols = si_data()
    path = daq_log(tmp_path, units_row=True)
    mapping = MAP.replace(', unit = "bar" }', " }").replace(
        'channel = "Boom_P_head" }', 'channel = "Boom_P_head", scale = 2.0, offset = -1.0 }')
    given = tmp_path / "my map.toml"
    given.write_text(mapping)
    log = read_log(path, options=ReadOptions(columns=given))
    expected = dict(cols, P1=(cols["P1"] / 1e5 * 2.0 - 1.0) * 1e5)
    assert_same(log, expected)


def test_map_format_table_overrides_detection(tmp_path):
    cols = si_data()
    path = daq_log(tmp_path)
    (tmp_path / "columns.toml").write_text(MAP + '[format]\nseparator = ";"\ndecimal = ","\n')
    assert_same(read_log(path), cols)


def test_mapped_channel_named_in_range_errors(tmp_path):
    cols = si_data()
    cols["P2"][20:25] = -3e5  # -3 bar
    path = daq_log(tmp_path, cols)
    (tmp_path / "columns.toml").write_text(MAP)
    with pytest.raises(InputError, match=r"daq\.csv: column 'Boom_P_rod' \(P2\), data row 21 "
                                         r"\(line 22\): pressure -3 bar"):
        read_log(path)


@pytest.mark.parametrize(("change", "needles"), [
    (('"Boom_P_head"', '"Boom_P_hed"'),
     ["columns.P1", "'Boom_P_hed' not in the file", "did you mean 'Boom_P_head'",
      "'Zeit', 'BoomAngle'"]),
    (("P1 = {", "P7 = {"), ["columns.P7", "unknown signal"]),
    (('unit = "deg"', 'unit = "grad"'), ["columns.q2.unit", "'grad'", "deg"]),
    (('unit = "deg"', 'unit = "bar"'), ["columns.q2.unit", "pressure unit"]),
    (("Pt = { value = 1.0e5 }", 'Pt = { value = 1.0e5, channel = "x" }'),
     ["columns.Pt", "either channel"]),
    (("P2 = {", "# P2 = {"), ["no channel for P2", "no columns.P2", "'Boom_P_rod'"]),
    (("[columns]", "[columns]\n[spare]"), ["unknown table [spare]"]),
    (('"P_supply"', '"U_CV1"'), ["columns.Ps and columns.v1 both use channel 'U_CV1'"]),
])
def test_bad_channel_map(tmp_path, change, needles):
    path = daq_log(tmp_path)
    (tmp_path / "columns.toml").write_text(MAP.replace(*change, 1))
    with pytest.raises(InputError) as info:
        read_log(path)
    message = str(info.value)
    assert "\n" not in message and ("columns.toml" in message or "daq.csv" in message)
    for n in needles:
        assert n in message, (n, message)


def test_bad_format_table(tmp_path):
    path = daq_log(tmp_path)
    (tmp_path / "columns.toml").write_text(MAP + '[format]\nseparator = "|"\n')
    with pytest.raises(InputError, match=r"columns\.toml: format: separator '\|'"):
        read_log(path)


# --- readings near vacuum ---------------------------------------------------------------


def vacuum_log(tmp_path: Path, low_bar: float, unit: str = "bar", n_low: int = 8,
               column: str = "P2") -> Path:
    cols = si_data(200)
    cols[column][30:30 + n_low] = low_bar * 1e5
    factor = {"bar": 1e5, "kPa": 1e3}[unit]
    names = {s: f"{s}[{unit}]" if s.startswith("P") else BRACKETED[s] for s in COLUMNS}
    path = tmp_path / "vac.csv"
    text = text_log(cols, BRACKETED)
    if unit != "bar":  # the pressures written in kPa but labelled bar: a unit mistake
        cols2 = {s: (v * 1e5 / factor if s.startswith("P") else v) for s, v in cols.items()}
        text = text_log(cols2, {s: n.replace(f"[{unit}]", "[bar]") for s, n in names.items()})
    path.write_text(text)
    return path


def test_readings_within_the_tolerance_are_vacuum(tmp_path, rig: Rig):
    path = vacuum_log(tmp_path, -1.3)
    log = read_log(path)
    assert log.data["P2"].min() == pytest.approx(-1.3e5)  # kept as read
    note = next(n for n in log.notices if "below vacuum" in n)
    assert "column 'P2[bar]': 8 readings below vacuum" in note
    assert "lowest -1.3 bar" in note and "0.5 bar" in note
    # counted as cavitation, and excluded from fitting
    prep = prepare(log, rig, IdentifySettings().preprocess)
    assert prep.n_cavitation >= 6 and not prep.mask[30:38].any() and prep.mask[100:150].all()


def test_readings_beyond_the_tolerance_are_refused(tmp_path):
    path = vacuum_log(tmp_path, -1.7)
    with pytest.raises(InputError, match=r"vac\.csv: column 'P2\[bar\]', data row 31 "
                                         r"\(line 32\): pressure -1\.7 bar.*8 rows out of "
                                         r"range \(below vacuum.*tolerance 0\.5 bar\)"):
        read_log(path)
    with pytest.raises(InputError, match="data row 31"):
        read_log(vacuum_log(tmp_path, -1.3), vacuum_tolerance=0.2e5)


def test_unit_mistake_hinted(tmp_path):
    path = vacuum_log(tmp_path, -0.99, unit="kPa", n_low=3, column="P1")
    with pytest.raises(InputError) as info:
        read_log(path)
    message = str(info.value)
    assert re.search(r"column 'P1\[bar\]', data row 1 .*pressure 4000 bar", message)
    assert "would be in range in kPa or Pa" in message and "is the unit bar right?" in message

"""Tests of the rig log reader (pvtool.identify.readers) and unit conversion (units)."""

from __future__ import annotations

import gzip
import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pvtool.errors import InputError
from pvtool.identify.readers import COLUMNS, RigLog, read_log
from pvtool.identify.readers.units import parse_column_name, to_si, unit_factor

N = 50
DT = 0.01
PSI = 6894.757293168


def base_columns(n: int = N) -> dict[str, list]:
    """A valid log in SI units, as column name -> values."""
    k = np.arange(n)
    cols: dict[str, np.ndarray] = {
        "t": k * DT,
        "q2": 0.2 + 0.1 * np.sin(k / 7.0),
        "P1": 5e6 + 1e5 * np.sin(k / 5.0),
        "P2": 2e6 + 5e4 * np.cos(k / 3.0),
        "Ps": np.full(n, 1.6e7),
        "Pt": np.full(n, 3e5),
    }
    for i in range(1, 6):
        cols[f"v{i}"] = np.linspace(0.0, 10.0, n) * (i / 5.0)
    return {name: list(values) for name, values in cols.items()}


def write_log(
    path: Path,
    cols: dict[str, Sequence],
    preamble: Sequence[str] = (),
    *,
    gz: bool = False,
    blank_after: Sequence[int] = (),
) -> Path:
    """Write ``cols`` as a CSV (optionally gzip) with comment lines before the header.

    ``blank_after`` lists data row numbers (1-based) after which a blank line is written.
    """
    lines = [*preamble, ",".join(cols)]
    for i, row in enumerate(zip(*cols.values(), strict=True), start=1):
        lines.append(",".join(v if isinstance(v, str) else repr(float(v)) for v in row))
        if i in blank_after:
            lines.append("")
    data = ("\n".join(lines) + "\n").encode("utf-8")
    path.write_bytes(gzip.compress(data) if gz else data)
    return path


def error_of(path: Path, **kwargs) -> str:
    with pytest.raises(InputError) as info:
        read_log(path, **kwargs)
    return str(info.value)


def where(path: Path, column: str | None, rows: str | None = None) -> str:
    """Regex: the file name, then the column, then the row(s)."""
    parts = [re.escape(path.name)]
    if column is not None:
        parts.append(re.escape(f"column '{column}'"))
    if rows is not None:
        parts.append(re.escape(rows) + (r"\b" if rows[-1].isdigit() else ""))
    return ".*".join(parts)


@pytest.fixture
def log_path(tmp_path: Path) -> Path:
    return tmp_path / "run1.csv"


# --- valid files ---------------------------------------------------------------------------


def test_valid_si_file_loads(log_path: Path) -> None:
    cols = base_columns()
    log = read_log(write_log(log_path, cols))
    assert isinstance(log, RigLog)
    assert log.path == log_path
    assert tuple(log.data.columns) == COLUMNS
    assert all(dtype == np.float64 for dtype in log.data.dtypes)
    assert len(log.data) == N
    assert isinstance(log.data.index, pd.RangeIndex)
    for name in COLUMNS:
        np.testing.assert_allclose(log.data[name], cols[name], rtol=1e-15)
    assert log.sample_time == pytest.approx(DT)
    assert log.jitter < 1e-6
    assert log.notices == ()
    assert log.extra_columns == ()
    assert log.metadata == {}
    assert log.payload_kg is None


def test_units_converted_to_si(log_path: Path) -> None:
    cols = base_columns()
    si = {name: np.asarray(values) for name, values in cols.items()}
    given = {
        "t[ms]": si["t"] * 1e3,
        "q2[deg]": np.degrees(si["q2"]),
        "P1 [bar]": si["P1"] / 1e5,
        "P2[ psi ]": si["P2"] / PSI,
        "Ps[kPa]": si["Ps"] / 1e3,
        "Pt[MPa]": si["Pt"] / 1e6,
        "v1[mV]": si["v1"] * 1e3,
        "v2[V]": si["v2"],
        "v3": si["v3"],
        "v4[mV]": si["v4"] * 1e3,
        "v5": si["v5"],
    }
    log = read_log(write_log(log_path, {k: list(v) for k, v in given.items()}))
    assert tuple(log.data.columns) == COLUMNS
    for name in COLUMNS:
        np.testing.assert_allclose(log.data[name], si[name], rtol=1e-12, atol=1e-12)
    assert log.sample_time == pytest.approx(DT)


def test_exact_unit_factors(log_path: Path) -> None:
    cols = base_columns()
    cols["P1[bar]"] = [2.0] * N
    cols["P2[psi]"] = [1.0] * N
    cols["q2[deg]"] = [180.0] * N
    del cols["P1"], cols["P2"], cols["q2"]
    log = read_log(write_log(log_path, cols))
    assert log.data["P1"].iloc[0] == 2e5
    assert log.data["P2"].iloc[0] == pytest.approx(6894.757293168, rel=1e-15)
    assert log.data["q2"].iloc[0] == pytest.approx(math.pi, rel=1e-15)


def test_shuffled_column_order(log_path: Path) -> None:
    cols = base_columns()
    order = ["v3", "P2", "t", "v5", "Pt", "q2", "v1", "Ps", "v4", "P1", "v2"]
    log = read_log(write_log(log_path, {name: cols[name] for name in order}))
    assert tuple(log.data.columns) == COLUMNS
    for name in COLUMNS:
        np.testing.assert_allclose(log.data[name], cols[name])


def test_metadata_and_payload(log_path: Path) -> None:
    preamble = [
        "# rig = boom test bench A",
        "# a plain comment, not metadata",
        "",
        "#payload_kg=250.5",
        "# note = first run = warm oil",
    ]
    log = read_log(write_log(log_path, base_columns(), preamble))
    assert log.metadata == {
        "rig": "boom test bench A",
        "payload_kg": "250.5",
        "note": "first run = warm oil",
    }
    assert log.payload_kg == 250.5


def test_payload_absent_is_none(log_path: Path) -> None:
    log = read_log(write_log(log_path, base_columns(), ["# rig = B"]))
    assert log.payload_kg is None
    assert log.metadata == {"rig": "B"}


def test_payload_zero(log_path: Path) -> None:
    log = read_log(write_log(log_path, base_columns(), ["# payload_kg = 0"]))
    assert log.payload_kg == 0.0


def test_gzip_file(tmp_path: Path) -> None:
    cols = base_columns()
    log = read_log(write_log(tmp_path / "run1.csv.gz", cols, ["# payload_kg = 12"], gz=True))
    np.testing.assert_allclose(log.data["P1"], cols["P1"])
    assert log.payload_kg == 12.0


def test_gzip_detected_by_magic_bytes(tmp_path: Path) -> None:
    cols = base_columns()
    log = read_log(write_log(tmp_path / "run1.csv", cols, gz=True))
    np.testing.assert_allclose(log.data["q2"], cols["q2"])


def test_extra_column_kept_with_notice(log_path: Path) -> None:
    cols = base_columns()
    cols["oil_temp[degC]"] = [40.0 + 0.1 * i for i in range(N)]
    cols["operator"] = ["anna"] * N
    log = read_log(write_log(log_path, cols))
    assert log.extra_columns == ("oil_temp[degC]", "operator")
    assert tuple(log.data.columns) == (*COLUMNS, "oil_temp[degC]", "operator")
    np.testing.assert_allclose(log.data["oil_temp[degC]"], cols["oil_temp[degC]"])
    assert list(log.data["operator"]) == ["anna"] * N
    assert any("extra column" in n and "oil_temp[degC]" in n for n in log.notices)


def test_pt_absent_is_zero_with_notice(log_path: Path) -> None:
    cols = base_columns()
    del cols["Pt"]
    log = read_log(write_log(log_path, cols))
    assert tuple(log.data.columns) == COLUMNS
    assert (log.data["Pt"] == 0.0).all()
    assert log.data["Pt"].dtype == np.float64
    assert any("Pt" in n and "0" in n for n in log.notices)


def test_jitter_notice(log_path: Path) -> None:
    cols = base_columns()
    t = np.arange(N) * DT
    t[10] += 0.1 * DT  # steps of 1.1 and 0.9 DT: 10% jitter
    cols["t"] = list(t)
    log = read_log(write_log(log_path, cols))
    assert log.jitter == pytest.approx(0.1, rel=1e-6)
    assert log.sample_time == pytest.approx(DT)
    assert any("jitter" in n for n in log.notices)


def test_small_jitter_no_notice(log_path: Path) -> None:
    cols = base_columns()
    t = np.arange(N) * DT
    t[10] += 0.005 * DT
    cols["t"] = list(t)
    log = read_log(write_log(log_path, cols))
    assert 0 < log.jitter < 0.01
    assert log.notices == ()


def test_drop_bad_rows(log_path: Path) -> None:
    cols = base_columns()
    for i in (19, 20, 21):  # data rows 20-22
        cols["P2"][i] = ""
    cols["v2"][39] = "n/a"  # data row 40
    log = read_log(write_log(log_path, cols), drop_bad_rows=True)
    assert len(log.data) == N - 4
    assert isinstance(log.data.index, pd.RangeIndex)
    expected_t = np.delete(np.arange(N) * DT, [19, 20, 21, 39])
    np.testing.assert_allclose(log.data["t"], expected_t)
    notice = next(n for n in log.notices if "dropped" in n)
    assert "4 rows" in notice and "data rows 20-22" in notice and "data row 40" in notice
    assert log.jitter < 1e-6  # steps across the dropped rows are not jitter


def test_blank_lines_and_crlf(log_path: Path) -> None:
    cols = base_columns()
    write_log(log_path, cols, ["# rig = x"], blank_after=[5, 6])
    log_path.write_bytes(log_path.read_bytes().replace(b"\n", b"\r\n"))
    log = read_log(log_path)
    assert len(log.data) == N
    np.testing.assert_allclose(log.data["P1"], cols["P1"])
    assert log.metadata == {"rig": "x"}


def test_large_log(log_path: Path) -> None:
    n = 100_000
    log = read_log(write_log(log_path, base_columns(n)))
    assert len(log.data) == n
    assert log.sample_time == pytest.approx(DT)


def test_custom_voltage_range(log_path: Path) -> None:
    cols = base_columns()
    cols["v4"][5] = 20.0
    log = read_log(write_log(log_path, cols), v_range=(-24.0, 24.0))
    assert log.data["v4"].iloc[5] == 20.0


# --- errors --------------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.csv"
    with pytest.raises(InputError, match=re.escape(path.name) + ".*not found"):
        read_log(path)


def test_directory(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="directory"):
        read_log(tmp_path)


@pytest.mark.parametrize("content", [b"", b"\n \n"])
def test_empty_file(log_path: Path, content: bytes) -> None:
    log_path.write_bytes(content)
    with pytest.raises(InputError, match=re.escape(log_path.name) + ".*empty file"):
        read_log(log_path)


def test_no_header(log_path: Path) -> None:
    log_path.write_text("# rig = A\n# payload_kg = 3\n\n", encoding="utf-8")
    with pytest.raises(InputError, match=re.escape(log_path.name) + ".*no header"):
        read_log(log_path)


def test_data_without_header(log_path: Path) -> None:
    text = "\n".join(",".join(["1.0"] * 11) for _ in range(20)) + "\n"
    log_path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=re.escape(log_path.name) + r".*line 1.*not a header"):
        read_log(log_path)


def test_header_only(log_path: Path) -> None:
    log_path.write_text("# rig = A\n" + ",".join(COLUMNS) + "\n\n", encoding="utf-8")
    with pytest.raises(InputError, match=re.escape(log_path.name) + r".*line 2.*no data rows"):
        read_log(log_path)


def test_binary_file(log_path: Path) -> None:
    log_path.write_bytes(b"t,q2\n\x00\x01\x02\xff\xfe")
    with pytest.raises(InputError, match=re.escape(log_path.name) + r".*line 2.*binary"):
        read_log(log_path)


def test_file_not_utf8_is_read_as_cp1252(log_path: Path) -> None:
    """Bytes that are not UTF-8 are read as Windows-1252, with a notice naming it."""
    write_log(log_path, base_columns(), ["# rig = M\xfcller"])
    raw = log_path.read_bytes().replace("ü".encode(), b"\xfc")  # Latin-1, not UTF-8
    log_path.write_bytes(raw)
    log = read_log(log_path)
    assert log.metadata["rig"] == "Müller"
    assert any("not UTF-8 (byte 0xfc on line 1): read as Windows-1252" in n
               for n in log.notices)


def test_corrupt_gzip(tmp_path: Path) -> None:
    path = write_log(tmp_path / "run1.csv.gz", base_columns(), gz=True)
    path.write_bytes(path.read_bytes()[:40])
    with pytest.raises(InputError, match=re.escape(path.name) + ".*gzip"):
        read_log(path)


def test_utf8_bom_accepted(log_path: Path) -> None:
    write_log(log_path, base_columns())
    log_path.write_bytes(b"\xef\xbb\xbf" + log_path.read_bytes())
    assert len(read_log(log_path).data) == N


@pytest.mark.parametrize("value", ["heavy", "-3", "nan", ""])
def test_bad_payload(log_path: Path, value: str) -> None:
    write_log(log_path, base_columns(), [f"# payload_kg = {value}"])
    with pytest.raises(InputError, match=re.escape(log_path.name) + ".*line 1.*payload_kg"):
        read_log(log_path)


def test_duplicate_metadata_key(log_path: Path) -> None:
    write_log(log_path, base_columns(), ["# payload_kg = 1", "# payload_kg = 2"])
    with pytest.raises(InputError, match=r"payload_kg.*lines 1 and 2"):
        read_log(log_path)


@pytest.mark.parametrize("column", ["t", "q2", "P1", "P2", "Ps", "v1", "v3", "v5"])
def test_missing_required_column(log_path: Path, column: str) -> None:
    cols = base_columns()
    del cols[column]
    with pytest.raises(
        InputError, match=where(log_path, column, "header (line 1)") + ".*missing required column"
    ):
        read_log(write_log(log_path, cols))


def test_several_missing_columns(log_path: Path) -> None:
    cols = base_columns()
    del cols["P2"], cols["v4"]
    with pytest.raises(
        InputError, match=re.escape(log_path.name) + r".*columns 'P2', 'v4', header \(line 1\)"
    ):
        read_log(write_log(log_path, cols))


def test_no_trailing_newline(log_path: Path) -> None:
    write_log(log_path, base_columns())
    log_path.write_bytes(log_path.read_bytes().rstrip(b"\n"))
    assert len(read_log(log_path).data) == N


def test_infinite_time_is_a_bad_value(log_path: Path) -> None:
    cols = base_columns()
    cols["t"][N - 1] = "inf"
    with pytest.raises(InputError, match=where(log_path, "t", f"data row {N}")):
        read_log(write_log(log_path, cols))


def test_missing_column_case_hint(log_path: Path) -> None:
    cols = base_columns()
    cols["p1"] = cols.pop("P1")
    with pytest.raises(InputError, match=where(log_path, "P1") + ".*did you mean 'p1'"):
        read_log(write_log(log_path, cols))


@pytest.mark.parametrize("second", ["P1", "P1[bar]", " P1 [ kPa ]"])
def test_duplicate_column(log_path: Path, second: str) -> None:
    cols = base_columns()
    names = [*cols, second]
    text = ",".join(names) + "\n"
    text += "".join(",".join(["1.0"] * len(names)) + "\n" for _ in range(N))
    log_path.write_text(text, encoding="utf-8")
    with pytest.raises(
        InputError, match=where(log_path, second.strip(), "header (line 1)") + ".*duplicate.*P1"
    ):
        read_log(log_path)


@pytest.mark.parametrize(
    ("name", "accepted"),
    [
        ("P1[atm]", "Pa, kPa, MPa, bar, psi"),
        ("P1[mpa]", "Pa, kPa, MPa, bar, psi"),
        ("q2[grad]", "rad, deg"),
        ("t[min]", "s, ms"),
        ("v2[kV]", "V, mV"),
    ],
)
def test_unknown_unit(log_path: Path, name: str, accepted: str) -> None:
    cols = base_columns()
    base = name.split("[")[0]
    cols[name] = cols.pop(base)
    with pytest.raises(InputError) as info:
        read_log(write_log(log_path, cols))
    message = str(info.value)
    assert re.search(where(log_path, None, "header (line 1)"), message)
    assert f"column '{name}'" in message
    assert f"accepted {unit_quantity(base)} units: {accepted}" in message


def unit_quantity(base: str) -> str:
    return {"t": "time", "q2": "angle", "v2": "voltage"}.get(base, "pressure")


def test_wrong_kind_of_unit(log_path: Path) -> None:
    cols = base_columns()
    cols["P1[deg]"] = cols.pop("P1")
    with pytest.raises(
        InputError, match=re.escape(log_path.name) + r".*column 'P1\[deg\]'.*angle unit.*pressure"
    ):
        read_log(write_log(log_path, cols))


@pytest.mark.parametrize("name", ["P1[bar", "P1[]", "P1[bar]x"])
def test_malformed_column_name(log_path: Path, name: str) -> None:
    cols = base_columns()
    cols[name] = cols.pop("P1")
    with pytest.raises(InputError, match=where(log_path, name, None)):
        read_log(write_log(log_path, cols))


def test_semicolon_separated_is_read(log_path: Path) -> None:
    """A semicolon-separated log is read: the separator is detected
    (tests/identify/readers/test_dialects.py has the dialects)."""
    cols = base_columns()
    write_log(log_path, cols)
    log_path.write_text(log_path.read_text().replace(",", ";"), encoding="utf-8")
    log = read_log(log_path)
    for name in COLUMNS:
        np.testing.assert_allclose(log.data[name], cols[name], rtol=1e-15)


def test_non_numeric_run(log_path: Path) -> None:
    cols = base_columns()
    for i in (19, 20, 21, 22):  # data rows 20-23
        cols["P2"][i] = "abc" if i % 2 else ""
    cols["v2"][39] = "x"  # data row 40
    # header on line 3 after two comment lines: data row 20 is line 23
    write_log(log_path, cols, ["# rig = A", "# payload_kg = 1"])
    message = error_of(log_path)
    assert re.search(where(log_path, "P2", "data rows 20-23 (lines 23-26)"), message)
    assert "5 bad rows in total" in message
    assert "--drop-bad-rows" in message
    with pytest.raises(InputError, match=where(log_path, "P2", "data rows 20-23")):
        read_log(log_path)


def test_missing_value_single_row(log_path: Path) -> None:
    cols = base_columns()
    cols["q2"][6] = ""
    with pytest.raises(InputError, match=where(log_path, "q2", "data row 7 (line 8)")):
        read_log(write_log(log_path, cols))


def test_short_row(log_path: Path) -> None:
    write_log(log_path, base_columns())
    lines = log_path.read_text(encoding="utf-8").splitlines()
    lines[12] = ",".join(lines[12].split(",")[:-2])  # data row 12 lacks v4, v5
    log_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(InputError, match=where(log_path, "v4", "data row 12 (line 13)")):
        read_log(log_path)


@pytest.mark.parametrize("row", [1, 30])
def test_row_with_too_many_fields(log_path: Path, row: int) -> None:
    write_log(log_path, base_columns())
    lines = log_path.read_text(encoding="utf-8").splitlines()
    lines[row] += ",1.0"
    log_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(
        InputError, match=where(log_path, None, f"data row {row} (line {row + 1})") + ".*fields"
    ):
        read_log(log_path)


def test_line_numbers_count_blank_lines(log_path: Path) -> None:
    cols = base_columns()
    cols["P1"][19] = "bad"  # data row 20; two blank lines before it
    write_log(log_path, cols, blank_after=[3, 10])
    with pytest.raises(InputError, match=where(log_path, "P1", "data row 20 (line 23)")):
        read_log(log_path)


def test_time_not_increasing(log_path: Path) -> None:
    cols = base_columns()
    cols["t"][29] = cols["t"][28]  # data row 30 repeats row 29
    with pytest.raises(
        InputError, match=where(log_path, "t", "data row 30") + ".*not strictly increasing"
    ):
        read_log(write_log(log_path, cols))


def test_time_decreasing_in_ms(log_path: Path) -> None:
    cols = base_columns()
    cols["t[ms]"] = [1000 * v for v in cols.pop("t")]
    cols["t[ms]"][9] = 50.0  # data row 10 goes back to 50 ms
    with pytest.raises(
        InputError, match=where(log_path, "t[ms]", "data row 10") + ".*50 ms after 80 ms"
    ):
        read_log(write_log(log_path, cols))


def test_non_uniform_sampling(log_path: Path) -> None:
    cols = base_columns()
    cols["t"] = [v + (0.5 if i >= 24 else 0.0) for i, v in enumerate(cols["t"])]
    with pytest.raises(
        InputError, match=where(log_path, "t", "data row 25") + ".*non-uniform sampling"
    ):
        read_log(write_log(log_path, cols))


def test_dropped_samples_are_gaps_not_jitter(log_path: Path) -> None:
    """Rows missing from the file (a DAQ's dropped samples: a step of 2 or 3 sample
    times) are read with a notice and left out of the jitter; 1.6 steps are an error."""
    cols = base_columns()
    for c in cols:
        cols[c] = [v for i, v in enumerate(cols[c]) if i not in (20, 31, 32)]
    log = read_log(write_log(log_path, cols))
    assert len(log.data) == N - 3 and log.sample_time == pytest.approx(DT)
    assert log.jitter < 1e-9
    assert any("2 gaps" in n and "missing samples" in n for n in log.notices), log.notices
    cols = base_columns()
    cols["t"] = [v + (0.6 * DT if i >= 24 else 0.0) for i, v in enumerate(cols["t"])]
    with pytest.raises(InputError, match="non-uniform sampling"):
        read_log(write_log(log_path, cols))


@pytest.mark.parametrize(
    ("name", "value", "shown"),
    [
        ("P1[bar]", 1200.0, "1200 bar"),
        ("P1[bar]", -1.5, "-1.5 bar"),
        ("Ps", -2e5, "-200000 Pa"),
        ("P2[MPa]", 100.0, "100 MPa"),
        ("Pt[psi]", 20000.0, "20000 psi"),
        ("P2", "inf", "inf Pa"),
    ],
)
def test_pressure_out_of_range(log_path: Path, name: str, value, shown: str) -> None:
    cols = base_columns()
    base = name.split("[")[0]
    factor = unit_factor("pressure", parse_column_name(name)[1])
    cols[name] = [v / factor for v in cols.pop(base)]
    cols[name][11] = value  # data row 12
    with pytest.raises(
        InputError, match=where(log_path, name, "data row 12") + f".*{re.escape(shown)}"
    ):
        read_log(write_log(log_path, cols))


@pytest.mark.parametrize(("name", "value"), [("v4", 12.0), ("v1", -0.5), ("v2[mV]", 10500.0)])
def test_voltage_out_of_range(log_path: Path, name: str, value: float) -> None:
    cols = base_columns()
    base = name.split("[")[0]
    factor = unit_factor("voltage", parse_column_name(name)[1])
    cols[name] = [v / factor for v in cols.pop(base)]
    cols[name][32] = value  # data row 33
    with pytest.raises(InputError, match=where(log_path, name, "data row 33") + ".*voltage"):
        read_log(write_log(log_path, cols))


def test_too_few_rows(log_path: Path) -> None:
    with pytest.raises(InputError, match=where(log_path, None, "data rows 1-5") + ".*at least 10"):
        read_log(write_log(log_path, base_columns(5)))


def test_too_few_rows_after_drop(log_path: Path) -> None:
    cols = base_columns(12)
    cols["P1"][3] = cols["P1"][4] = cols["P1"][5] = "?"
    path = write_log(log_path, cols)
    with pytest.raises(InputError, match=where(log_path, None, "data rows 1-12") + ".*left"):
        read_log(path, drop_bad_rows=True)


@pytest.mark.parametrize(
    "make",
    [
        lambda p: p.write_bytes(b""),
        lambda p: p.write_text(",".join(COLUMNS) + "\n", encoding="utf-8"),
        lambda p: write_log(p, {k: v for k, v in base_columns().items() if k != "t"}),
        lambda p: write_log(p, {**base_columns(), "P1": ['"x\ny"'] * N}),
        lambda p: write_log(p, {**base_columns(), "P1": [2e9] * N}),
        lambda p: p.write_text('t,"q2\n[deg]"\n' + "1,2\n" * 20, encoding="utf-8"),
    ],
    ids=["empty", "header_only", "missing_column", "quoted_newline", "range", "newline_in_name"],
)
def test_error_message_is_one_line(log_path: Path, make) -> None:
    make(log_path)
    with pytest.raises(InputError) as info:
        read_log(log_path)
    message = str(info.value)
    assert "\n" not in message and "\r" not in message
    assert log_path.name in message
    assert info.value.exit_code == 2


def test_invalid_v_range(log_path: Path) -> None:
    with pytest.raises(ValueError, match="v_range"):
        read_log(write_log(log_path, base_columns()), v_range=(10.0, 0.0))


# --- units ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("P1[bar]", ("P1", "bar")),
        ("P1 [bar]", ("P1", "bar")),
        ("  q2 [ deg ]  ", ("q2", "deg")),
        ("t", ("t", None)),
        ("oil temp", ("oil temp", None)),
    ],
)
def test_parse_column_name(name: str, expected: tuple[str, str | None]) -> None:
    assert parse_column_name(name) == expected


@pytest.mark.parametrize("name", ["", "[bar]", "P1[bar", "P1]", "P1[]", "P1[a][b]"])
def test_parse_column_name_malformed(name: str) -> None:
    with pytest.raises(InputError):
        parse_column_name(name)


@pytest.mark.parametrize(
    ("quantity", "unit", "factor"),
    [
        ("pressure", None, 1.0),
        ("pressure", "Pa", 1.0),
        ("pressure", "kPa", 1e3),
        ("pressure", "MPa", 1e6),
        ("pressure", "bar", 1e5),
        ("pressure", "psi", 6894.757293168),
        ("angle", "rad", 1.0),
        ("angle", "deg", math.pi / 180),
        ("time", "s", 1.0),
        ("time", "ms", 1e-3),
        ("voltage", "V", 1.0),
        ("voltage", "mV", 1e-3),
    ],
)
def test_to_si(quantity: str, unit: str | None, factor: float) -> None:
    values = [0.0, 1.0, -2.5]
    out = to_si(values, quantity, unit)
    assert out.dtype == np.float64
    np.testing.assert_allclose(out, np.array(values) * factor, rtol=1e-15)


def test_to_si_errors() -> None:
    with pytest.raises(InputError, match=r"column 'P1\[atm\]'.*accepted pressure units"):
        to_si([1.0], "pressure", "atm", column="P1[atm]")
    with pytest.raises(InputError, match="'ms' is a time unit, not a voltage unit"):
        to_si([1.0], "voltage", "ms")
    with pytest.raises(ValueError, match="quantity"):
        to_si([1.0], "force", "N")

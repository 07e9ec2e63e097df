"""Fuzzing the rig log reader with mutated valid logs (truncation, byte flips, swapped
columns, dropped lines): every file is either refused with a one-line InputError naming
the file, or read to exactly what an independent parse of the same bytes says."""

from __future__ import annotations

import re

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from pvtool.errors import InputError
from pvtool.identify.readers import read_log

HEADER = "t[ms],q2[deg],P1[bar],Ps[psi],P2[kPa],Pt[bar],v1,v2,v3,v4,v5[mV]"
ROWS = [f"{i:.1f},{-5.7 + 0.01 * i:.4f},{18.7 + 0.01 * i:.3f},{1000 + (i % 7):.1f},"
        f"{300 + i:.1f},1.0,0,{3.8 if i % 50 < 25 else 0},0,0,{2000 + i:.0f}"
        for i in range(60)]
VALID = ("# payload_kg = 10\n# rig = fuzz\n" + HEADER + "\n" + "\n".join(ROWS) + "\n").encode()
FACTOR = {"ms": 1e-3, "s": 1.0, "deg": np.pi / 180, "rad": 1.0, "bar": 1e5, "psi": 6894.757293168,
          "kPa": 1e3, "MPa": 1e6, "Pa": 1.0, "mV": 1e-3, "V": 1.0}


KNOWN = ("t", "q2", "P1", "P2", "Ps", "Pt", "v1", "v2", "v3", "v4", "v5")


def independent_parse(text: str) -> dict[str, np.ndarray]:
    """A plain parse of a log: comments, header with [units], float rows, SI units."""
    lines = [ln.rstrip("\r") for ln in text.split("\n") if ln.strip()]
    body = [ln for ln in lines if not ln.startswith("#")]
    header = body[0].split(",")
    cols: dict[str, np.ndarray] = {}
    rows = [ln.split(",") for ln in body[1:]]
    for j, name in enumerate(header):
        m = re.fullmatch(r"\s*([^\[\]]*?)\s*(?:\[\s*([^\]]*?)\s*\])?\s*", name)
        if m is None or m.group(1) not in KNOWN:
            continue  # an extra column: kept by the reader, not compared here
        base, unit = m.group(1), m.group(2)
        cols[base] = np.array([float(r[j]) for r in rows]) * (FACTOR[unit] if unit else 1.0)
    if "Pt" not in cols:  # optional: 0 when absent
        cols["Pt"] = np.zeros(len(rows))
    return cols


def decoded(data: bytes) -> str:
    """The text as the contract reads bytes without a BOM: UTF-8, else Windows-1252, else
    Latin-1."""
    for encoding in ("utf-8", "cp1252"):
        try:
            return data.decode(encoding)
        except UnicodeDecodeError:
            pass
    return data.decode("latin-1")


def _mutate(data: bytes, kind: str, pos: int, byte: int) -> bytes:
    pos = pos % len(data)
    lines = data.split(b"\n")
    if kind == "truncate":
        return data[:pos]
    if kind == "flip":
        return data[:pos] + bytes([byte]) + data[pos + 1:]
    if kind == "drop_line":
        del lines[pos % len(lines)]
        return b"\n".join(lines)
    # swap two columns in the header and every row alike: the same data, reordered
    rows = [ln.split(b",") if ln and not ln.startswith(b"#") else ln for ln in lines]
    i, j = pos % 11, (pos // 11 + byte) % 11
    for r in rows:
        if isinstance(r, list) and len(r) == 11:
            r[i], r[j] = r[j], r[i]
    return b"\n".join(b",".join(r) if isinstance(r, list) else r for r in rows)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["truncate", "flip", "drop_line", "swap_columns"]),
       pos=st.integers(0, 10_000), byte=st.integers(0, 255))
@example(kind="flip", pos=96, byte=13)  # a lone CR in the first data row (found by the fuzzer)
def test_mutated_logs_are_refused_or_read_right(tmp_path_factory, kind, pos, byte):
    path = tmp_path_factory.mktemp("fuzz") / "log.csv"
    data = _mutate(VALID, kind, pos, byte)
    path.write_bytes(data)
    try:
        log = read_log(path)
    except InputError as err:
        msg = str(err)
        assert "\n" not in msg and str(path) in msg
        return
    ref = independent_parse(decoded(data))
    for col in KNOWN:
        np.testing.assert_allclose(log.data[col].to_numpy(), ref[col], rtol=1e-12,
                                   atol=1e-12, err_msg=col)
    assert np.all(np.diff(log.data["t"].to_numpy()) > 0)
    assert log.data[["P1", "P2", "Ps"]].to_numpy().min() > -1e5


def test_the_unmutated_log_reads():
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "log.csv"
        p.write_bytes(VALID)
        log = read_log(p)
        assert log.payload_kg == 10.0 and len(log.data) == 60
        assert log.data["P2"].iloc[0] == 300e3 and log.data["v5"].iloc[0] == 2.0

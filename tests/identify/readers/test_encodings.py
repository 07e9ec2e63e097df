"""Text logs in the encodings lab exports use (docs/rig-logs.md, "Formats"), written here
byte by byte: UTF-8 with and without BOM, UTF-16 LE/BE and UTF-32 with a BOM, and
Windows-1252 or Latin-1 when the bytes are not UTF-8; and a channel map's
``[format] encoding``. Each reads to the same numbers and says which encoding it read."""

from __future__ import annotations

import codecs
from pathlib import Path

import numpy as np
import pytest

from pvtool.errors import InputError
from pvtool.identify.readers import COLUMNS, ReadOptions, read_log

N = 40
DT = 0.001
LAB = {"t": "Zeit", "q2": "Winkel", "P1": "Druck_Kopf", "P2": "Druck_Stange",
       "Ps": "Druck_Versorgung", "Pt": "Druck_Tank", **{f"v{i}": f"U_V{i}" for i in range(1, 6)}}
UNITS = {"t": "s", "q2": "rad", "P1": "bar", "P2": "bar", "Ps": "bar", "Pt": "bar",
         **{f"v{i}": "V" for i in range(1, 6)}}
MAP = "[columns]\n" + "".join(f'{s} = {{ channel = "{c}" }}\n' for s, c in LAB.items())


def si_data() -> dict[str, np.ndarray]:
    k = np.arange(N)
    cols = {"t": k * DT, "q2": 0.1 + 0.01 * np.sin(k / 7.0), "P1": 4e6 + 1e5 * np.sin(k / 5.0),
            "P2": 1.5e6 + 5e4 * np.cos(k / 4.0), "Ps": np.full(N, 6.9e6), "Pt": np.full(N, 1e5)}
    for i in range(1, 6):
        cols[f"v{i}"] = np.round(np.linspace(0.0, 8.0, N) * i / 5.0, 3)
    return cols


def export(cols: dict[str, np.ndarray], title: str = "Prüfstand B, Bediener Müller €",
           lab: bool = True) -> str:
    """A German DAQ export: a title line, ``;`` separators, decimal commas, a units row
    (``lab``: the lab's channel names; else pvtool's names with a metadata comment)."""
    factor = {"s": 1.0, "rad": 1.0, "bar": 1e5, "V": 1.0}
    if lab:
        lines = [title, ";".join(LAB[s] for s in COLUMNS), ";".join(UNITS[s] for s in COLUMNS)]
    else:
        lines = [f"# operator = {title}", ";".join(f"{s}[{UNITS[s]}]" for s in COLUMNS)]
    lines += [";".join(repr(float(cols[s][r] / factor[UNITS[s]])).replace(".", ",")
                       for s in COLUMNS) for r in range(N)]
    return "\r\n".join(lines) + "\r\n"


def assert_same(log, cols) -> None:
    for s in COLUMNS:
        np.testing.assert_allclose(log.data[s], cols[s], rtol=1e-12, atol=1e-9, err_msg=s)


ENCODED = {  # how the bytes are written, the notice's words (None: no notice)
    "utf-8": (lambda text: text.encode("utf-8"), None),
    "utf-8 BOM": (lambda text: codecs.BOM_UTF8 + text.encode("utf-8"), None),
    "utf-16 LE BOM": (lambda text: codecs.BOM_UTF16_LE + text.encode("utf-16-le"),
                      "read as UTF-16 LE text"),
    "utf-16 BE BOM": (lambda text: codecs.BOM_UTF16_BE + text.encode("utf-16-be"),
                      "read as UTF-16 BE text"),
    "utf-32 BOM": (lambda text: text.encode("utf-32"), "read as UTF-32 LE text"),
    "cp1252": (lambda text: text.encode("cp1252"), "read as Windows-1252 (cp1252)"),
}


@pytest.mark.parametrize("name", list(ENCODED))
@pytest.mark.parametrize("lab", [False, True])
def test_encodings_are_detected(tmp_path: Path, name: str, lab: bool) -> None:
    write, notice = ENCODED[name]
    cols = si_data()
    path = tmp_path / "export.csv"
    path.write_bytes(write(export(cols, lab=lab)))
    if lab:
        (tmp_path / "columns.toml").write_text(MAP)
    log = read_log(path)
    assert_same(log, cols)
    if not lab:
        assert log.metadata["operator"] == "Prüfstand B, Bediener Müller €"
    notes = [n for n in log.notices if "read as" in n]
    assert len(notes) == (notice is not None), log.notices
    assert notice is None or notice in notes[0]


def test_cp1252_notice_names_the_byte_and_the_fix(tmp_path: Path) -> None:
    path = tmp_path / "export.csv"
    path.write_bytes(export(si_data(), lab=False).encode("cp1252"))
    note = next(n for n in read_log(path).notices if "Windows-1252" in n)
    assert note.startswith("not UTF-8 (byte 0xfc on line 1): read as Windows-1252 (cp1252)")
    assert '[format] encoding = "..."' in note


def test_bytes_cp1252_leaves_undefined_are_latin1(tmp_path: Path) -> None:
    """0x81 is not a cp1252 character: the file is read as Latin-1."""
    text = export(si_data(), title="Müller \x81", lab=False)
    path = tmp_path / "export.csv"
    path.write_bytes(text.encode("latin-1"))
    log = read_log(path)
    assert log.metadata["operator"] == "Müller \x81"
    assert any("read as Latin-1 (ISO 8859-1)" in n for n in log.notices)


def test_encoding_of_the_channel_map(tmp_path: Path) -> None:
    """``[format] encoding`` is used as given: cp1252 bytes read as cp1252 with a notice
    naming the map; as UTF-8 they are an error naming the line and the key."""
    cols = si_data()
    path = tmp_path / "export.csv"
    path.write_bytes(export(cols).encode("cp1252"))
    given = tmp_path / "map.toml"
    given.write_text(MAP + '[format]\nencoding = "cp1252"\n')
    log = read_log(path, options=ReadOptions(columns=given))
    assert_same(log, cols)
    assert "read as cp1252 text (format.encoding of map.toml)" in log.notices
    given.write_text(MAP + '[format]\nencoding = "utf-8"\n')
    with pytest.raises(InputError) as info:
        read_log(path, options=ReadOptions(columns=given))
    message = str(info.value)
    assert message.startswith(f"{path}: line 1: not valid utf-8")
    assert "format.encoding of map.toml gives 'utf-8'" in message


@pytest.mark.parametrize("value", ["klingon", "rot13", "", "1"])
def test_unknown_encoding_in_the_map(tmp_path: Path, value: str) -> None:
    path = tmp_path / "export.csv"
    path.write_bytes(export(si_data()).encode("cp1252"))
    given = tmp_path / "map.toml"
    quoted = value if value == "1" else f'"{value}"'
    given.write_text(MAP + f"[format]\nencoding = {quoted}\n")
    with pytest.raises(InputError) as info:
        read_log(path, options=ReadOptions(columns=given))
    message = str(info.value)
    assert message.startswith(f"{given}: format.encoding")
    assert ("must be a string" if value == "1" else f"unknown text encoding {value!r}") \
        in message

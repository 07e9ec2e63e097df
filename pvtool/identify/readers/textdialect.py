"""Dialects of text logs as data acquisition systems write them: the encoding (UTF-8 with
or without BOM, UTF-16 or UTF-32 with a BOM, UTF-16 recognised by its NUL bytes, else
Windows-1252 or Latin-1 when the bytes are not UTF-8), the separator (``,``
``;`` tab, from the header), the decimal mark (``,`` when the numbers of the first rows
use it and the separator is not a comma) and a row of units under the header."""

from __future__ import annotations

import codecs
import csv
import re

from pvtool.identify.readers.source import Source
from pvtool.identify.readers.units import UNIT_FACTORS

SEPARATORS = (",", ";", "\t")
"""Separators tried, in order of preference on a tie."""

_COMMA_NUMBER = re.compile(r'^\s*"?[+-]?\d*,\d+(?:[eE][+-]?\d+)?"?\s*$')
_DOT_NUMBER = re.compile(r'^\s*"?[+-]?\d*\.\d+(?:[eE][+-]?\d+)?"?\s*$')
_KNOWN_UNITS = {u for factors in UNIT_FACTORS.values() for u in factors}
_NO_UNIT = {"", "-", "()", "[]"}
#: Byte order marks, UTF-32's before UTF-16's (which they start with).
_BOMS = ((codecs.BOM_UTF32_LE, "utf-32", "UTF-32 LE"),
         (codecs.BOM_UTF32_BE, "utf-32", "UTF-32 BE"),
         (codecs.BOM_UTF16_LE, "utf-16", "UTF-16 LE"),
         (codecs.BOM_UTF16_BE, "utf-16", "UTF-16 BE"))


def decode(src: Source, raw: bytes, encoding: str | None = None, given_by: str = ""
           ) -> tuple[str, str, str | None]:
    """The text of ``raw``, the encoding it was read with and a notice naming it (None for
    UTF-8). ``encoding`` (None: detect) is the one ``given_by`` names (a channel map's
    ``format.encoding``); detected: a BOM first (UTF-8, UTF-16, UTF-32), then UTF-16
    without BOM by its NUL bytes, then strict UTF-8, then cp1252, then Latin-1 (cp1252
    leaves five bytes undefined)."""
    if not raw.strip():
        raise src.error(None, None, "empty file")
    if encoding is not None:
        return _decode_given(src, raw, encoding, given_by)
    wide = _bom(raw) or _utf16(raw)
    if wide is not None:
        codec, label = wide
        try:
            text = raw.decode(codec)
        except UnicodeDecodeError as err:
            raise src.error(None, None, f"{label} text that does not decode (byte offset "
                            f"{err.start}): {err.reason}; save it as UTF-8") from None
        if "\x00" in text:
            raise src.error(None, None, f"binary data (NUL character in {label} text)")
        return text.removeprefix("\ufeff"), codec, f"read as {label} text"
    if b"\x00" in raw:
        line = raw.count(b"\n", 0, raw.index(b"\x00")) + 1
        raise src.error(
            None, f"line {line}", "binary data (NUL byte); expected a CSV text file"
        )
    try:
        return raw.decode("utf-8-sig"), "utf-8", None
    except UnicodeDecodeError as err:
        first = err.start
    line = raw.count(b"\n", 0, first) + 1
    try:
        text, codec, label = raw.decode("cp1252"), "cp1252", "Windows-1252 (cp1252)"
    except UnicodeDecodeError:
        text, codec, label = raw.decode("latin-1"), "latin-1", "Latin-1 (ISO 8859-1)"
    return text, codec, (f"not UTF-8 (byte 0x{raw[first]:02x} on line {line}): read as "
                         f"{label}; if that is wrong, give the file's encoding in a "
                         'channel map: [format] encoding = "..."')


def _decode_given(src: Source, raw: bytes, encoding: str, given_by: str
                  ) -> tuple[str, str, str | None]:
    """``raw`` decoded with the ``encoding`` that ``given_by`` names (a BOM of it
    dropped)."""
    codec = codecs.lookup(encoding).name
    try:
        text = raw.decode("utf-8-sig" if codec == "utf-8" else codec)
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise src.error(None, f"line {line}", f"not valid {encoding} (byte offset "
                        f"{err.start}): {err.reason}; {given_by} gives {encoding!r}: "
                        "correct it, or remove it to detect the encoding") from None
    if "\x00" in text:
        raise src.error(None, None, f"binary data (NUL character in {encoding} text, the "
                        f"encoding {given_by} gives)")
    note = None if codec == "utf-8" else f"read as {encoding} text ({given_by})"
    return text.removeprefix("\ufeff"), codec, note


def _bom(raw: bytes) -> tuple[str, str] | None:
    """The codec and its label of a byte order mark at the start of ``raw`` (UTF-8's is
    left to the UTF-8 decoding)."""
    for bom, codec, label in _BOMS:
        if raw.startswith(bom):
            return codec, label
    return None


def _utf16(raw: bytes) -> tuple[str, str] | None:
    """UTF-16 LE or BE when every other byte of the start is NUL (ASCII text in UTF-16,
    without BOM), else None."""
    head = raw[:400]
    if len(head) >= 8 and len(head) % 2 == 0:
        if head[1::2].count(0) == len(head) // 2 and head[0::2].count(0) == 0:
            return "utf-16-le", "UTF-16 LE"
        if head[0::2].count(0) == len(head) // 2 and head[1::2].count(0) == 0:
            return "utf-16-be", "UTF-16 BE"
    return None


def fields_of(line: str, sep: str) -> list[str]:
    """The fields of one line (csv quoting rules); csv.Error passes through."""
    return next(csv.reader([line], delimiter=sep), [])


def detect_separator(header: str) -> str:
    """The separator that splits the header line into the most fields (``,`` on a tie)."""
    best, most = ",", 0
    for sep in SEPARATORS:
        try:
            n = len(fields_of(header, sep))
        except csv.Error:
            continue
        if n > most:
            best, most = sep, n
    return best


def detect_decimal(lines: list[str], sep: str) -> str:
    """``","`` when the separator is not a comma and the fields of ``lines`` have numbers
    with a decimal comma but none with a decimal point; else ``"."``."""
    if sep == ",":
        return "."
    comma = dot = False
    for line in lines:
        try:
            fields = fields_of(line, sep)
        except csv.Error:
            continue
        comma = comma or any(_COMMA_NUMBER.match(f) for f in fields)
        dot = dot or any(_DOT_NUMBER.match(f) for f in fields)
    return "," if comma and not dot else "."


def is_number(text: str, decimal: str = ".") -> bool:
    """Whether ``text`` reads as a number with the decimal mark ``decimal``."""
    text = text.strip().strip('"')
    if decimal == ",":
        text = text.replace(",", ".")
    try:
        float(text)
    except ValueError:
        return False
    return True


def units_row(fields: list[str], decimal: str) -> list[str | None] | None:
    """The units of a row of units (``bar``, ``[bar]``, ``(bar)``, empty or ``-`` for
    none), or None when the row is not one: a units row has no number and at least one
    unit pvtool knows."""
    if any(is_number(f, decimal) for f in fields):
        return None
    units = [_unit_text(f) for f in fields]
    if not any(u in _KNOWN_UNITS for u in units if u is not None):
        return None
    return units


def _unit_text(field: str) -> str | None:
    text = field.strip()
    if len(text) >= 2 and (text[0], text[-1]) in (("[", "]"), ("(", ")")):
        text = text[1:-1].strip()
    return None if text in _NO_UNIT else text

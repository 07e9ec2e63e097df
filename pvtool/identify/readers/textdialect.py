"""Dialects of text logs as data acquisition systems write them: the encoding (UTF-8 with
or without BOM, UTF-16 with a BOM or recognised by its NUL bytes), the separator (``,``
``;`` tab, from the header), the decimal mark (``,`` when the numbers of the first rows
use it and the separator is not a comma) and a row of units under the header."""

from __future__ import annotations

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


def decode(src: Source, raw: bytes) -> tuple[str, str | None]:
    """The text of ``raw`` and a notice naming a non-UTF-8 encoding (None for UTF-8)."""
    if not raw.strip():
        raise src.error(None, None, "empty file")
    encoding = _utf16(raw)
    if encoding is not None:
        try:
            text = raw.decode(encoding)
        except UnicodeDecodeError as err:
            raise src.error(None, None, f"UTF-16 text that does not decode (byte offset "
                            f"{err.start}): {err.reason}; save it as UTF-8") from None
        if "\x00" in text:
            raise src.error(None, None, "binary data (NUL character in UTF-16 text)")
        return text.removeprefix("\ufeff"), "read as UTF-16 text"
    if b"\x00" in raw:
        line = raw.count(b"\n", 0, raw.index(b"\x00")) + 1
        raise src.error(
            None, f"line {line}", "binary data (NUL byte); expected a UTF-8 CSV text file"
        )
    try:
        return raw.decode("utf-8-sig"), None
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise src.error(
            None, f"line {line}", f"not valid UTF-8 (byte offset {err.start}): {err.reason}"
        ) from None


def _utf16(raw: bytes) -> str | None:
    """``"utf-16"`` with a BOM, ``"utf-16-le"``/``"-be"`` when every other byte of the
    start is NUL (ASCII text in UTF-16), else None."""
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return "utf-16"
    head = raw[:400]
    if len(head) >= 8 and len(head) % 2 == 0:
        if head[1::2].count(0) == len(head) // 2 and head[0::2].count(0) == 0:
            return "utf-16-le"
        if head[0::2].count(0) == len(head) // 2 and head[1::2].count(0) == 0:
            return "utf-16-be"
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

"""Reader of rig logs in CSV text (``.csv`` / ``.csv.gz``), the format of ``RIG_LOG_FORMAT.md``.

The text is decoded (gzip recognised by its content, UTF-8 with an optional BOM), the
``# key = value`` metadata lines before the header collected, the header and the body
parsed as comma-separated values; the checked log comes from
:func:`~pvtool.identify.readers.riglog.checked_log`. Messages name the data rows as
numbered from 1 after the header, blank lines not counted, with their file lines.
"""

from __future__ import annotations

import csv
import gzip
import os
import re
import warnings
import zlib
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from pvtool.identify.readers.riglog import (
    RigLog,
    Table,
    check_v_range,
    checked_columns,
    checked_log,
    payload_of,
)
from pvtool.identify.readers.source import Source

_GZIP_MAGIC = b"\x1f\x8b"
_META_RE = re.compile(r"^#+\s*(?P<key>[A-Za-z_][A-Za-z0-9_.\-]*)\s*=\s*(?P<value>.*?)\s*$")
_TOKENIZE_RE = re.compile(r"Expected (?P<want>\d+) fields in line (?P<line>\d+), saw (?P<saw>\d+)")


def read_csv_log(
    path: str | os.PathLike[str],
    *,
    drop_bad_rows: bool = False,
    v_range: tuple[float, float] = (0.0, 10.0),
) -> RigLog:
    """Read and check a CSV rig log (``.csv``, or gzip-compressed ``.csv.gz``, gzip
    recognised by its content); the parameters, the result and the errors are those of
    :func:`pvtool.identify.readers.read_log`."""
    v_range = check_v_range(v_range)
    path = Path(path)
    src = _CsvSource(path)
    text = _decode(src, _read_bytes(src, path))
    metadata, meta_lines, header, body = _split_preamble(src, text)
    payload_kg = payload_of(src, metadata, {k: f"line {n}" for k, n in meta_lines.items()})
    names, bases, units = checked_columns(src, _header_fields(src, header))
    frame = _read_body(src, body, names)
    table = Table(frame=frame, names=names, bases=bases, units=units, metadata=metadata,
                  payload_kg=payload_kg)
    return checked_log(src, table, drop_bad_rows=drop_bad_rows, v_range=v_range)


class _CsvSource(Source):
    """A CSV file for the messages: header position and lazy data-row -> file-line map."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.header_line = 0
        self.body = ""
        self._lines: NDArray[np.int64] | None = None

    def set_header(self, line: int, body: str) -> None:
        """The header is file line ``line``; ``body`` is the text after it."""
        self.header_line = line
        self.header = f"header (line {line})"
        self.body = body

    def line_of(self, pos: int) -> int:
        """File line (1-based) of data row position ``pos`` (0-based)."""
        if self._lines is None:
            body_lines = self.body.split("\n")
            nonblank = [i for i, s in enumerate(body_lines) if s.strip()]
            self._lines = np.asarray(nonblank, dtype=np.int64) + self.header_line + 1
        return int(self._lines[pos])

    def data_row_of_line(self, body_line: int) -> int:
        """Data row number (1-based) of the 1-based line ``body_line`` of the body."""
        return sum(1 for s in self.body.split("\n")[:body_line] if s.strip())

    def rows(self, first: int, last: int | None = None) -> str:
        """Describe data row positions ``first``..``last`` (0-based) for a message."""
        if last is None or last == first:
            return f"data row {first + 1} (line {self.line_of(first)})"
        return (
            f"data rows {first + 1}-{last + 1} (lines {self.line_of(first)}-{self.line_of(last)})"
        )


def _read_bytes(src: Source, path: Path) -> bytes:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise src.error(None, None, "file not found") from None
    except IsADirectoryError:
        raise src.error(None, None, "is a directory, not a rig log file") from None
    except OSError as err:
        raise src.error(None, None, f"cannot read file: {err.strerror or err}") from None
    if raw[:2] == _GZIP_MAGIC:
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as err:
            raise src.error(None, None, f"corrupt gzip file: {err}") from None
    return raw


def _decode(src: Source, raw: bytes) -> str:
    if not raw.strip():
        raise src.error(None, None, "empty file")
    if b"\x00" in raw:
        line = raw.count(b"\n", 0, raw.index(b"\x00")) + 1
        raise src.error(
            None, f"line {line}", "binary data (NUL byte); expected a UTF-8 CSV text file"
        )
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise src.error(
            None, f"line {line}", f"not valid UTF-8 (byte offset {err.start}): {err.reason}"
        ) from None


def _split_preamble(src: _CsvSource, text: str
                    ) -> tuple[dict[str, str], dict[str, int], str, str]:
    """Return metadata, the line of each metadata key, the header line and the text after it."""
    metadata: dict[str, str] = {}
    meta_line: dict[str, int] = {}
    pos, line_no = 0, 0
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        line = text[pos:end].strip()
        pos, line_no = end + 1, line_no + 1
        if not line:
            continue
        if not line.startswith("#"):
            src.set_header(line_no, text[pos:])
            return metadata, meta_line, line, src.body
        match = _META_RE.match(line)
        if match is None:
            continue
        key, value = match.group("key"), match.group("value")
        if key in metadata:
            raise src.error(
                None,
                f"line {line_no}",
                f"metadata key {key!r} given twice (lines {meta_line[key]} and {line_no})",
            )
        metadata[key], meta_line[key] = value, line_no
    raise src.error(None, None, "no header row (the file has only comments or blank lines)")


def _header_fields(src: Source, header: str) -> list[str]:
    """The fields of the header line (comma-separated, not numbers)."""
    where = src.header
    try:
        fields = next(csv.reader([header]))
    except csv.Error as err:
        raise src.error(None, where, f"cannot parse the header: {err}") from None
    if len(fields) == 1 and any(sep in fields[0] for sep in ";\t"):
        raise src.error(None, where, "columns must be separated by commas")
    if all(_is_number(f) for f in fields):
        raise src.error(
            None,
            where,
            "looks like data, not a header; the first non-comment line must name the columns",
        )
    return fields


def _read_body(src: _CsvSource, body: str, names: list[str]) -> pd.DataFrame:
    head = body[:65536].split("\n")
    if len(body) > 65536:
        head.pop()  # possibly cut
    first = next((s for s in head if s.strip()), None)
    if first is not None:
        try:
            n_fields = len(next(csv.reader([first])))
        except csv.Error as err:
            raise src.error(None, src.rows(0), f"cannot parse the row: {err}") from None
        if n_fields > len(names):
            raise src.error(
                None,
                src.rows(0),
                f"{n_fields} fields but the header has {len(names)} columns",
            )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            frame = pd.read_csv(
                StringIO(body),
                header=None,
                names=names,
                index_col=False,
                skip_blank_lines=True,
                low_memory=False,
            )
        except pd.errors.ParserError as err:
            message = str(err).strip()
            match = _TOKENIZE_RE.search(message)
            if match is None:
                raise src.error(None, None, f"cannot parse CSV: {message}") from None
            body_line = int(match.group("line"))
            raise src.error(
                None,
                f"data row {src.data_row_of_line(body_line)} (line {body_line + src.header_line})",
                f"{match.group('saw')} fields but the header has {len(names)} columns",
            ) from None
    for w in caught:
        if issubclass(w.category, pd.errors.ParserWarning):
            raise src.error(None, None, f"cannot parse CSV: {w.message}")
    return frame


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True

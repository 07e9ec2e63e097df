"""Reader of rig logs in text (``.csv`` / ``.csv.gz``, TSV), the format of
docs/rig-logs.md ("File", "Columns") and the dialects data acquisition systems write
("Formats").

The text is decoded (gzip recognised by its content; in the encoding of the map's
``[format]``, else the one :func:`~pvtool.identify.readers.textdialect.decode` detects),
the ``# key = value`` metadata lines before the header collected (with a channel map,
title lines before the header naming its channels are skipped), the separator (``,``
``;`` tab) found from the header and the decimal mark from the first rows (unless the
options or the map's ``[format]`` give them), a row of units under the header read as
the channels' units, and the body parsed; the channels are resolved
(:mod:`~pvtool.identify.readers.channels`) and the checked log comes from
:func:`~pvtool.identify.readers.riglog.checked_log`. Messages name the data rows as
numbered from 1 after the header (and a units row), blank lines not counted, with their
file lines. :func:`text_header` reads a log as far as its channels (for ``pvtool
columns``, which finds the header above the first data row).
"""

from __future__ import annotations

import csv
import os
import re
import warnings
import zlib
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from pvtool.errors import InputError
from pvtool.identify.readers.channelmap import ChannelMap, check_dialect
from pvtool.identify.readers.channels import FileChannels, resolve, select, table_of
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import RigLog, check_v_range, checked_log, payload_of
from pvtool.identify.readers.source import Source, read_bytes
from pvtool.identify.readers.textdialect import (
    SEPARATORS,
    decode,
    detect_decimal,
    detect_separator,
    fields_of,
    is_number,
    units_row,
)

_GZIP_MAGIC = b"\x1f\x8b"
#: A gzip log may expand to GZIP_RATIO times its size, at least GZIP_FLOOR bytes
#: (:func:`gunzip_limit`).
GZIP_RATIO = 100
GZIP_FLOOR = 64 << 20
#: Most fields in a text log's header: a rig log has tens of channels, a bench's full
#: export a few hundred; beyond this the file is not a log (and every field costs a
#: column of the frame).
MAX_FIELDS = 4096
_META_RE = re.compile(r"^#+\s*(?P<key>[A-Za-z_][A-Za-z0-9_.\-]*)\s*=\s*(?P<value>.*?)\s*$")
_TOKENIZE_RE = re.compile(r"Expected (?P<want>\d+) fields in line (?P<line>\d+), saw (?P<saw>\d+)")
#: Most title lines searched for the header naming a channel map's channels.
_MAX_TITLE_LINES = 50


def read_csv_log(path: str | os.PathLike[str], options: ReadOptions,
                 chmap: ChannelMap | None = None) -> RigLog:
    """Read and check a text rig log (``.csv``, ``.tsv``, ``.txt``, or gzip-compressed,
    gzip recognised by its content) with the reading ``options`` and the channel map
    ``chmap`` (None: the log names pvtool's columns); the result and the errors are those
    of :func:`pvtool.identify.readers.read_log`."""
    v_range = check_v_range(options.v_range)
    head = text_header(Path(path), options, chmap)
    src, found = head.src, head.found
    payload_kg = payload_of(src, head.metadata,
                            {k: f"line {n}" for k, n in head.meta_lines.items()})
    sel = resolve(src, found, chmap)
    frame = _read_body(src, head.body, found.names, head.sep, head.decimal)
    found.text_of = lambda name: _column_text(head, name)
    frame, notes = select(src, sel, frame, found)
    table = table_of(src, sel, frame, head.metadata, payload_kg, head.notices + notes)
    return checked_log(src, table, drop_bad_rows=options.drop_bad_rows, v_range=v_range,
                       vacuum_tolerance=options.vacuum_tolerance)


@dataclass
class TextHeader:
    """A text log up to its body: the file (``src``), its channels and their units, the
    text of the data rows, the dialect (separator, decimal mark, encoding), the metadata
    with the line of each key, and the notices so far."""

    src: _CsvSource
    found: FileChannels
    body: str
    sep: str
    decimal: str
    encoding: str
    metadata: dict[str, str]
    meta_lines: dict[str, int]
    notices: list[str]


def text_header(path: Path, options: ReadOptions, chmap: ChannelMap | None,
                find_header: bool = False) -> TextHeader:
    """Decode a text log and read it up to its body. The header is the line that names
    the map's channels (``chmap``), else the first line that is not a comment; with
    ``find_header``, the line above the first data row (and its units row)."""
    src = _CsvSource(path)
    given = None if chmap is None else chmap.encoding
    text, encoding, notice = decode(src, _read_bytes(src), given,
                                    f"format.encoding of {chmap.path.name}" if chmap else "")
    notices = [notice] if notice else []
    sep, decimal = _dialect(options, chmap)
    wanted = [] if chmap is None else [e.channel for e in chmap.entries.values() if e.channel]
    header_at = _line_above_data(text, sep) if find_header else None
    metadata, meta_lines, header, body = _split_preamble(src, text, wanted, sep, notices,
                                                         header_at)
    del text  # the body is a copy: one copy of a long log's text less in memory
    sep = sep or detect_separator(header)
    fields = _header_fields(src, header, sep, decimal or ".")
    if len(fields) > MAX_FIELDS:
        raise src.error(None, src.header, f"{len(fields)} fields in the header, more than "
                        f"the {MAX_FIELDS} of a rig log export; check the separator "
                        "(--separator) or that the file is a log")
    head = [s for s in body[:65536].split("\n")[:60] if s.strip()]
    decimal = decimal or detect_decimal(head, sep)
    found = FileChannels(names=_channel_names(fields, mangle=chmap is not None
                                              or find_header))
    body = _units_row(src, found, body, sep, decimal)
    return TextHeader(src, found, body, sep, decimal, encoding, metadata, meta_lines,
                      notices)


def _line_above_data(text: str, sep: str | None) -> int | None:
    """The file line (1-based) of the header of a log with title lines: the last line
    above the first data row (a line of two or more fields, most of them numbers) that
    is neither a comment nor a units row; None when no data row is in the first lines."""
    candidate = None
    for line_no, line in enumerate(text[:1 << 20].split("\n")[:_MAX_TITLE_LINES + 10],
                                   start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if any(_mostly_numbers(line, c) for c in ((sep,) if sep else SEPARATORS)):
            return candidate
        try:
            fields = fields_of(line, sep or detect_separator(line))
        except csv.Error:
            continue
        if units_row(fields, ".") is None:
            candidate = line_no
    return None


def _mostly_numbers(line: str, sep: str) -> bool:
    """Whether two or more, and most, of the non-empty fields of ``line`` split at
    ``sep`` are numbers (with a decimal point or comma)."""
    try:
        fields = [f for f in fields_of(line, sep) if f.strip()]
    except csv.Error:
        return False
    numbers = sum(is_number(f, ".") or is_number(f, ",") for f in fields)
    return numbers >= 2 and 2 * numbers > len(fields)


def _dialect(options: ReadOptions, chmap: ChannelMap | None) -> tuple[str | None, str | None]:
    """Separator and decimal mark given by the options, else by the map (None: detect)."""
    sep, decimal = check_dialect("reading options", options.separator, options.decimal)
    if chmap is not None:
        sep, decimal = sep or chmap.separator, decimal or chmap.decimal
    if sep == "," and decimal == ",":
        raise InputError("reading options: separator and decimal mark cannot both be ','")
    return sep, decimal


def _channel_names(fields: list[str], mangle: bool) -> list[str]:
    """The header's names, stripped; with a channel map, empty and repeated names (of
    channels the map cannot mean) are made unique as ``(field N)``."""
    names = [f.strip() for f in fields]
    if not mangle:
        return names
    seen: set[str] = set()
    out = []
    for i, name in enumerate(names, start=1):
        out.append(name if name and name not in seen else f"{name} (field {i})".strip())
        seen.add(name)
    return out


def _units_row(src: _CsvSource, found: FileChannels, body: str, sep: str, decimal: str
               ) -> str:
    """Read a row of units right under the header into ``found.units``; return the body
    after it."""
    end = 0
    while end < len(body):
        nxt = body.find("\n", end)
        nxt = len(body) if nxt < 0 else nxt
        line = body[end:nxt]
        if line.strip():
            break
        end = nxt + 1
    else:
        return body
    try:
        units = units_row(fields_of(line, sep), decimal)
    except csv.Error:
        units = None
    if units is None:
        return body
    line_no = src.header_line + body.count("\n", 0, end) + 1
    found.units = {n: u for n, u in zip(found.names, units, strict=False) if u is not None}
    found.unit_where = f"the units row (line {line_no})"
    rest = body[nxt + 1:]
    src.set_header(src.header_line, rest, body_line=line_no)
    return rest


class _CsvSource(Source):
    """A CSV file for the messages: header position and lazy data-row -> file-line map."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.header_line = 0
        self.body = ""
        self._lines: NDArray[np.int64] | None = None

    def set_header(self, line: int, body: str, body_line: int | None = None) -> None:
        """The header is file line ``line``; ``body`` is the text of the data rows, after
        file line ``body_line`` (default: the header; a units row may come between)."""
        self.header_line = line if body_line is None else body_line
        self.header = f"header (line {line})"
        self.body = body
        self._lines = None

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


def gunzip_limit(compressed: int) -> int:
    """Most bytes a gzip log of ``compressed`` bytes may expand to: :data:`GZIP_RATIO`
    times its size, at least :data:`GZIP_FLOOR` (text logs compress 3-10 times; a
    thousandfold expansion is a file of repeated bytes, not a log, and would only fill
    the memory)."""
    return max(GZIP_FLOOR, GZIP_RATIO * compressed)


def _read_bytes(src: Source) -> bytes:
    raw = read_bytes(src)
    if raw[:2] != _GZIP_MAGIC:
        return raw
    limit = gunzip_limit(len(raw))
    out, rest = [], raw
    try:
        while rest[:2] == _GZIP_MAGIC:  # each member of a multi-member gzip file
            d = zlib.decompressobj(wbits=31)
            out.append(d.decompress(rest, limit + 1 - sum(map(len, out))))
            if sum(map(len, out)) > limit:
                raise src.error(None, None, f"gzip data expands beyond {limit >> 20} MiB, the "
                                f"most for {len(raw)} compressed bytes: not a rig log (a "
                                "log's text compresses 3-10 times); give the log itself")
            if not d.eof:
                raise EOFError("compressed file ended before the end-of-stream marker")
            rest = d.unused_data
    except (OSError, EOFError, zlib.error) as err:
        raise src.error(None, None, f"corrupt gzip file: {err}") from None
    return b"".join(out)


def _split_preamble(src: _CsvSource, text: str, wanted: list[str], sep: str | None,
                    notices: list[str], header_at: int | None = None
                    ) -> tuple[dict[str, str], dict[str, int], str, str]:
    """Return metadata, the line of each metadata key, the header line and the text after
    it. With ``wanted`` channels (a channel map's), the header is the first line that
    names them all (the lines before it are a DAQ's title lines, skipped with a notice);
    when none does, the first line that is not a comment. ``header_at``: the header is
    that file line (the lines before it are title lines)."""
    metadata: dict[str, str] = {}
    meta_line: dict[str, int] = {}
    best: tuple[int, int, int, str] | None = None  # (-channels named, line, pos, text)
    titles = 0
    pos, line_no = 0, 0
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        line = text[pos:end].strip()
        pos, line_no = end + 1, line_no + 1
        if not line:
            continue
        if line.startswith("#"):
            _metadata_line(src, line, line_no, metadata, meta_line)
            continue
        if header_at is not None and line_no < header_at:
            continue
        named = _names_count(line, wanted, sep) if wanted else 0
        if best is None or -named < best[0]:
            best = (-named, line_no, pos, line)
        if named == len(wanted) or titles >= _MAX_TITLE_LINES:
            break
        titles += 1
    if best is None:
        raise src.error(None, None, "no header row (the file has only comments or blank lines)")
    named, line_no, pos, line = best  # all the map's channels, else the most of them
    titles = sum(1 for s in text[:pos].split("\n")[:line_no - 1] if s.strip()
                 and not s.strip().startswith("#"))
    if titles and -named == len(wanted):
        notices.append(f"skipped {titles} title {'line' if titles == 1 else 'lines'} "
                       f"before the header (line {line_no})")
    src.set_header(line_no, text[pos:])
    return metadata, meta_line, line, src.body


def _names_count(line: str, wanted: list[str], sep: str | None) -> int:
    """How many of the ``wanted`` channel names ``line`` has as fields."""
    try:
        names = {f.strip() for f in fields_of(line, sep or detect_separator(line))}
    except csv.Error:
        return 0
    return sum(w in names for w in wanted)


def _metadata_line(src: Source, line: str, line_no: int, metadata: dict[str, str],
                   meta_line: dict[str, int]) -> None:
    """Collect a ``# key = value`` comment line (other comments are ignored)."""
    match = _META_RE.match(line)
    if match is None:
        return
    key, value = match.group("key"), match.group("value")
    if key in metadata:
        raise src.error(
            None,
            f"line {line_no}",
            f"metadata key {key!r} given twice (lines {meta_line[key]} and {line_no})",
        )
    metadata[key], meta_line[key] = value, line_no


def _header_fields(src: Source, header: str, sep: str, decimal: str) -> list[str]:
    """The fields of the header line (not numbers)."""
    where = src.header
    try:
        fields = fields_of(header, sep)
    except csv.Error as err:
        raise src.error(None, where, f"cannot parse the header: {err}") from None
    if all(is_number(f, decimal) for f in fields):
        raise src.error(
            None,
            where,
            "looks like data, not a header; the first non-comment line must name the columns",
        )
    return fields


def _column_text(head: TextHeader, name: str) -> pd.Series:
    """The column ``name`` of the body as written (the rows of :func:`_read_body`)."""
    return pd.read_csv(BytesIO(head.body.encode("utf-8")), encoding="utf-8", header=None,
                       names=head.found.names, usecols=[name], dtype=str, sep=head.sep,
                       index_col=False, skip_blank_lines=True)[name]


def _read_body(src: _CsvSource, body: str, names: list[str], sep: str, decimal: str
               ) -> pd.DataFrame:
    head = body[:65536].split("\n")
    if len(body) > 65536:
        head.pop()  # possibly cut
    first = next((s for s in head if s.strip()), None)
    if first is not None:
        try:
            n_fields = len(fields_of(first, sep))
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
            # bytes, not StringIO (which holds 4 bytes per character): a long log's
            # parse then needs about half the memory
            frame = pd.read_csv(
                BytesIO(body.encode("utf-8")),
                encoding="utf-8",
                header=None,
                names=names,
                sep=sep,
                decimal=decimal,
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

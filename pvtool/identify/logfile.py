"""Reader of rig logs (``.csv`` / ``.csv.gz``), the input of ``pvtool identify``.

The file format is the contract in ``RIG_LOG_FORMAT.md``. `read_log` either returns a
`RigLog` whose data are in SI units or raises `InputError` with a one-line message naming
the file, the column and the data row(s). Data rows are numbered from 1 after the header,
blank lines not counted; the file line number is given too.
"""

from __future__ import annotations

import csv
import gzip
import math
import os
import re
import warnings
import zlib
from dataclasses import dataclass
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from pvtool.errors import InputError
from pvtool.identify.units import (
    COLUMN_QUANTITIES,
    SI_UNITS,
    parse_column_name,
    unit_factor,
)

COLUMNS: tuple[str, ...] = ("t", "q2", "P1", "P2", "Ps", "Pt", "v1", "v2", "v3", "v4", "v5")
"""Known columns in the order of `RigLog.data`."""

REQUIRED_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c != "Pt")
"""Columns a rig log must have (``Pt`` is optional and defaults to 0 Pa)."""

PRESSURE_BOUNDS: tuple[float, float] = (-1e5, 1e8)
"""Open interval of physical gauge pressures, Pa (above -1 bar, below 100 MPa)."""

MIN_ROWS = 10
"""Fewest data rows a usable log has."""

JITTER_ERROR = 0.5
"""Largest tolerated ``max |dt - median(dt)| / median(dt)``; above it sampling is non-uniform."""

JITTER_NOTICE = 0.01
"""Jitter above which a notice is given."""

_GZIP_MAGIC = b"\x1f\x8b"
_META_RE = re.compile(r"^#+\s*(?P<key>[A-Za-z_][A-Za-z0-9_.\-]*)\s*=\s*(?P<value>.*?)\s*$")
_TOKENIZE_RE = re.compile(r"Expected (?P<want>\d+) fields in line (?P<line>\d+), saw (?P<saw>\d+)")


@dataclass(frozen=True, eq=False)
class RigLog:
    """A rig log loaded and checked, with its data in SI units.

    Attributes
    ----------
    path : Path
        The file it was read from.
    data : pandas.DataFrame
        One row per sample (index 0..n-1), float64 columns in this order:
        ``t`` time since start of the log, s; ``q2`` boom joint angle (positive = boom up),
        rad; ``P1`` head-end and ``P2`` rod-end chamber pressure, Pa gauge; ``Ps`` supply and
        ``Pt`` tank pressure at the valve block, Pa gauge (``Pt`` is 0 when the log has
        none); ``v1``..``v5`` command voltage of cartridge valves 1..5, V. Then the extra
        columns of the file, unconverted and named as in the file.
    metadata : dict of str to str
        All ``# key = value`` comment lines before the header.
    payload_kg : float or None
        Payload mass on the arm, kg (metadata ``payload_kg``); None when not given.
    extra_columns : tuple of str
        Names of the extra (unknown) columns kept in `data`.
    notices : tuple of str
        Human-readable notices: extra columns kept and ignored, ``Pt`` missing, rows
        dropped, timing jitter.
    sample_time : float
        Median time step, s.
    jitter : float
        ``max |dt - sample_time| / sample_time`` over the time steps (steps across dropped
        rows excluded), dimensionless.
    """

    path: Path
    data: pd.DataFrame
    metadata: dict[str, str]
    payload_kg: float | None
    extra_columns: tuple[str, ...]
    notices: tuple[str, ...]
    sample_time: float
    jitter: float


def read_log(
    path: str | os.PathLike[str],
    *,
    drop_bad_rows: bool = False,
    v_range: tuple[float, float] = (0.0, 10.0),
) -> RigLog:
    """Read and check a rig log.

    Parameters
    ----------
    path : path
        A ``.csv`` or gzip-compressed ``.csv.gz`` file (gzip is recognised by its content).
    drop_bad_rows : bool
        Drop rows with missing or non-numeric values in the known columns (with a notice)
        instead of refusing the file.
    v_range : tuple of float
        Valve command range ``(low, high)``, V, inclusive.

    Returns
    -------
    RigLog
        The data in SI units with metadata and notices.

    Raises
    ------
    InputError
        The file breaks the format; the one-line message names the file, the column and
        the data row(s).
    """
    v_low, v_high = (float(v) for v in v_range)
    if not v_low < v_high:
        raise ValueError(f"v_range must be (low, high) with low < high, got {v_range!r}")
    path = Path(path)
    src = _Source(path)
    text = _decode(src, _read_bytes(src, path))
    metadata, meta_lines, header, body = _split_preamble(src, text)
    payload_kg = _payload(src, metadata, meta_lines)
    names, bases, units = _parse_header(src, header)
    frame = _read_body(src, body, names)

    n_rows = len(frame)
    if n_rows == 0:
        raise src.error(None, f"header (line {src.header_line})", "no data rows after the header")
    if n_rows < MIN_ROWS:
        raise src.error(
            None, src.rows(0, n_rows - 1), f"only {n_rows} data rows; at least {MIN_ROWS} needed"
        )

    col_of = dict(zip(bases, names, strict=True))
    present = [c for c in COLUMNS if c in col_of]
    raw = {c: _numeric(frame[col_of[c]]) for c in present}

    keep = _bad_rows(src, raw, col_of, drop_bad_rows)
    notices: list[str] = []
    extras = tuple(n for n, b in zip(names, bases, strict=True) if b not in COLUMN_QUANTITIES)
    if extras:
        notices.append(
            f"kept and ignored {_plural(len(extras), 'extra column')}: "
            + ", ".join(repr(e) for e in extras)
        )
    if "Pt" not in col_of:
        notices.append("column Pt (tank pressure) missing: assumed 0 Pa gauge")
    if keep is not None:
        n_dropped = n_rows - keep.size
        notices.append(
            f"dropped {_plural(n_dropped, 'row')} with missing or non-numeric values "
            f"({_runs_text(src, np.setdiff1d(np.arange(n_rows), keep))}); "
            "the time steps across them are excluded from the jitter check"
        )
        if keep.size < MIN_ROWS:
            raise src.error(
                None,
                src.rows(0, n_rows - 1),
                f"only {keep.size} data rows left after dropping {n_dropped} bad rows; "
                f"at least {MIN_ROWS} needed",
            )
        raw = {c: v[keep] for c, v in raw.items()}
        rows = keep
    else:
        rows = np.arange(n_rows)

    factors = {c: unit_factor(COLUMN_QUANTITIES[c], units[col_of[c]]) for c in present}
    si = {c: raw[c] * factors[c] for c in present}

    sample_time, jitter = _check_time(src, si["t"], raw["t"], rows, col_of["t"], units)
    if jitter > JITTER_NOTICE:
        notices.append(
            f"timing jitter: time steps deviate up to {100 * jitter:.3g}% from the median "
            f"sample time {sample_time:.6g} s"
        )
    for c in present:
        quantity = COLUMN_QUANTITIES[c]
        if quantity == "pressure":
            _check_range(src, si[c], raw[c], rows, col_of[c], units, PRESSURE_BOUNDS, "pressure")
        elif quantity == "voltage":
            _check_range(src, si[c], raw[c], rows, col_of[c], units, (v_low, v_high), "voltage")

    columns: dict[str, object] = {}
    for c in COLUMNS:
        columns[c] = si[c] if c in si else np.zeros(rows.size)
    for e in extras:
        columns[e] = frame[e].iloc[rows].reset_index(drop=True)
    data = pd.DataFrame(columns)
    return RigLog(
        path=path,
        data=data,
        metadata=metadata,
        payload_kg=payload_kg,
        extra_columns=extras,
        notices=tuple(notices),
        sample_time=sample_time,
        jitter=jitter,
    )


class _Source:
    """File label, header position and lazy data-row -> file-line mapping for messages."""

    def __init__(self, path: Path) -> None:
        self.label = str(path)
        self.header_line = 0
        self.body = ""
        self._lines: NDArray[np.int64] | None = None

    def error(self, column: str | list[str] | None, where: str | None, problem: str) -> InputError:
        """Build the one-line error ``file: column 'c', where: problem``."""
        parts = [self.label]
        if isinstance(column, list) and len(column) == 1:
            column = column[0]
        if isinstance(column, list):
            column = ", ".join(repr(c) for c in column)
            parts.append(f"columns {column}" + (f", {where}" if where else ""))
        elif column is not None:
            parts.append(f"column {column!r}" + (f", {where}" if where else ""))
        elif where:
            parts.append(where)
        return InputError(_one_line(": ".join([*parts, problem])))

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


def _read_bytes(src: _Source, path: Path) -> bytes:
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


def _decode(src: _Source, raw: bytes) -> str:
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


def _split_preamble(src: _Source, text: str) -> tuple[dict[str, str], dict[str, int], str, str]:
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
            src.header_line = line_no
            src.body = text[pos:]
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


def _payload(src: _Source, metadata: dict[str, str], lines: dict[str, int]) -> float | None:
    if "payload_kg" not in metadata:
        return None
    value = metadata["payload_kg"]
    try:
        mass = float(value)
    except ValueError:
        mass = math.nan
    if not (math.isfinite(mass) and mass >= 0.0):
        raise src.error(
            None,
            f"line {lines['payload_kg']}",
            f"metadata payload_kg = {value!r} is not a non-negative number of kilograms",
        )
    return mass


def _parse_header(src: _Source, header: str) -> tuple[list[str], list[str], dict[str, str | None]]:
    """Return stripped column names, their base names and the unit of each name."""
    where = f"header (line {src.header_line})"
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
    names: list[str] = []
    bases: list[str] = []
    units: dict[str, str | None] = {}
    first_of: dict[str, str] = {}
    for i, field in enumerate(fields, start=1):
        name = field.strip()
        if not name:
            raise src.error(None, where, f"field {i} has no column name")
        try:
            base, unit = parse_column_name(name)
        except InputError as err:
            problem = str(err).removeprefix(f"column {name!r}: ")
            raise src.error(name, where, problem) from None
        if base in first_of:
            other = first_of[base]
            same = "" if other == name else f" ({other!r} and {name!r} are the same column)"
            raise src.error(name, where, f"duplicate column {base!r}{same}")
        first_of[base] = name
        quantity = COLUMN_QUANTITIES.get(base)
        if quantity is not None:
            try:
                unit_factor(quantity, unit)
            except InputError as err:
                raise src.error(name, where, str(err)) from None
        names.append(name)
        bases.append(base)
        units[name] = unit
    missing = [c for c in REQUIRED_COLUMNS if c not in first_of]
    if missing:
        lower = {b.lower(): n for b, n in first_of.items()}
        hints = [f"{lower[c.lower()]!r} for {c!r}?" for c in missing if c.lower() in lower]
        hint = f" (names are case-sensitive: did you mean {', '.join(hints)})" if hints else ""
        raise src.error(
            missing,
            where,
            f"missing required {_plural(len(missing), 'column', numbered=False)}{hint}; "
            f"found: {', '.join(names)}",
        )
    return names, bases, units


def _read_body(src: _Source, body: str, names: list[str]) -> pd.DataFrame:
    head = body[:65536].split("\n")
    if len(body) > 65536:
        head.pop()  # possibly cut
    first = next((s for s in head if s.strip()), None)
    if first is not None:
        n_fields = len(next(csv.reader([first])))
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


def _numeric(column: pd.Series) -> NDArray[np.float64]:
    """Column values as float64; missing and non-numeric entries become NaN."""
    if column.dtype.kind in "fiu":
        return column.to_numpy(dtype=np.float64)
    return pd.to_numeric(column.astype("str"), errors="coerce").to_numpy(dtype=np.float64)


def _bad_rows(
    src: _Source,
    raw: dict[str, NDArray[np.float64]],
    col_of: dict[str, str],
    drop: bool,
) -> NDArray[np.intp] | None:
    """Check for missing/non-numeric values; return kept row positions if rows are dropped.

    ``t`` and ``q2`` must be finite; pressures and voltages must not be NaN (infinite ones
    are caught by the range checks, which show the value).
    """
    bad = {c: (~np.isfinite(v) if c in ("t", "q2") else np.isnan(v)) for c, v in raw.items()}
    any_bad = np.logical_or.reduce(list(bad.values()))
    if not any_bad.any():
        return None
    if drop:
        return np.flatnonzero(~any_bad)
    first = int(np.argmax(any_bad))
    column = next(c for c in raw if bad[c][first])
    last = _run_end(bad[column], first)
    n_bad = int(any_bad.sum())
    columns = [col_of[c] for c in raw if bad[c].any()]
    problem = (
        f"{_plural(last - first + 1, 'missing or non-numeric value')}; "
        f"{_plural(n_bad, 'bad row')} in total (columns {', '.join(columns)}); "
        "use --drop-bad-rows to drop them"
    )
    raise src.error(col_of[column], src.rows(first, last), problem)


def _check_time(
    src: _Source,
    t: NDArray[np.float64],
    t_raw: NDArray[np.float64],
    rows: NDArray[np.intp],
    name: str,
    units: dict[str, str | None],
) -> tuple[float, float]:
    """Check that ``t`` (s) strictly increases and is close to uniform; return (dt, jitter)."""
    unit = units[name] or SI_UNITS["time"]
    dt = np.diff(t)
    nonpos = dt <= 0.0
    if nonpos.any():
        k = int(np.argmax(nonpos))
        raise src.error(
            name,
            src.rows(int(rows[k + 1])),
            f"time not strictly increasing: {t_raw[k + 1]:.9g} {unit} after {t_raw[k]:.9g} "
            f"{unit} at data row {rows[k] + 1}; {_plural(int(nonpos.sum()), 'such step')}",
        )
    steps = np.flatnonzero(np.diff(rows) == 1)
    if steps.size == 0:
        steps = np.arange(dt.size)
    dts = dt[steps]
    median = float(np.median(dts))
    deviation = np.abs(dts - median) / median
    jitter = float(deviation.max())
    if jitter > JITTER_ERROR:
        over = deviation > JITTER_ERROR
        k = int(steps[int(np.argmax(over))])
        factor = unit_factor("time", units[name])
        raise src.error(
            name,
            src.rows(int(rows[k + 1])),
            f"non-uniform sampling: time step {dt[k] / factor:.6g} {unit} vs median "
            f"{median / factor:.6g} {unit} (deviation {100 * deviation[np.argmax(over)]:.4g}% "
            f"> {100 * JITTER_ERROR:.0f}%); {_plural(int(over.sum()), 'such step')}",
        )
    return median, jitter


def _check_range(
    src: _Source,
    si: NDArray[np.float64],
    raw: NDArray[np.float64],
    rows: NDArray[np.intp],
    name: str,
    units: dict[str, str | None],
    bounds: tuple[float, float],
    quantity: str,
) -> None:
    """Check ``si`` against ``bounds`` (open for pressure, closed for voltage), SI units."""
    low, high = bounds
    if quantity == "pressure":
        ok = (si > low) & (si < high)
        text = "outside the physical range ({lo} {u}, {hi} {u}) gauge"
    else:
        ok = (si >= low) & (si <= high)
        text = "outside the valve command range [{lo} {u}, {hi} {u}]"
    if ok.all():
        return
    unit = units[name] or SI_UNITS[quantity]
    factor = unit_factor(quantity, units[name])
    k = int(np.argmax(~ok))
    where = text.format(lo=f"{low / factor:.6g}", hi=f"{high / factor:.6g}", u=unit)
    raise src.error(
        name,
        src.rows(int(rows[k])),
        f"{quantity} {raw[k]:.9g} {unit} {where}; {_plural(int((~ok).sum()), 'row')} out of range",
    )


def _run_end(mask: NDArray[np.bool_], first: int) -> int:
    """Last index of the run of True in ``mask`` that starts at ``first``."""
    after = np.flatnonzero(~mask[first:])
    return first + int(after[0]) - 1 if after.size else mask.size - 1


def _runs_text(src: _Source, positions: NDArray[np.intp], limit: int = 3) -> str:
    """Describe sorted row positions as runs, e.g. 'data rows 3-5 (lines 7-9), ...'."""
    breaks = np.flatnonzero(np.diff(positions) != 1)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [positions.size - 1]))
    parts = [
        src.rows(int(positions[s]), int(positions[e])) for s, e in zip(starts, ends, strict=True)
    ]
    more = len(parts) - limit
    return ", ".join(parts[:limit]) + (f" and {more} more runs" if more > 0 else "")


def _plural(n: int, noun: str, numbered: bool = True) -> str:
    word = noun if n == 1 else noun + "s"
    return f"{n} {word}" if numbered else word


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _one_line(message: str) -> str:
    return message.replace("\r", "\\r").replace("\n", "\\n")

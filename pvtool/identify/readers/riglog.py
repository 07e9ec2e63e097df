"""The checked rig log (docs/rig-logs.md) that every log reader produces.

A reader parses its file format into a :class:`Table` (the column names with their
units, the values as read, the metadata) and hands it to :func:`checked_log`, which
applies the contract of the format: enough rows, no missing or non-numeric values
(unless they are dropped), strictly increasing and nearly uniform time, pressures and
commands in range. It returns a :class:`RigLog` in SI units or raises ``InputError``
with a one-line message naming the file, the column and the data row(s) (as the
:class:`~pvtool.identify.readers.source.Source` of the format describes them: the CSV
reader adds the file lines). :func:`checked_columns` and :func:`payload_of` are the
contract's checks of the header and of the metadata, called by the readers while they
parse.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from pvtool.errors import InputError
from pvtool.identify.readers.ranges import check_range, pressure_bounds, vacuum_notice
from pvtool.identify.readers.source import Source, map_fix, plural
from pvtool.identify.readers.units import (
    COLUMN_QUANTITIES,
    SI_UNITS,
    parse_column_name,
    unit_factor,
)

COLUMNS: tuple[str, ...] = ("t", "q2", "P1", "P2", "Ps", "Pt", "v1", "v2", "v3", "v4", "v5")
"""Known columns in the order of `RigLog.data`."""

REQUIRED_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c != "Pt")
"""Columns a rig log must have (``Pt`` is optional and defaults to 0 Pa)."""

CONSTANT = " (constant)"
"""End of the column name of a signal the channel map makes a constant."""

MIN_ROWS = 10
"""Fewest data rows a usable log has."""

JITTER_ERROR = 0.5
"""Largest tolerated ``max |dt - median(dt)| / median(dt)``; above it sampling is non-uniform."""

JITTER_NOTICE = 0.01
"""Jitter above which a notice is given."""

MAX_GAP_SAMPLES = 10
"""Most samples missing in a row that a time step may skip (dropped by the acquisition):
a step within ``GAP_TOLERANCE`` of 2 to ``MAX_GAP_SAMPLES + 1`` sample times is a gap."""

GAP_TOLERANCE = 0.25
"""Largest deviation (in sample times) of a gap from a whole number of sample times."""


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
    channels : dict of str to (str, str)
        Per signal read from a channel (not a constant, not ``Pt`` left out): the
        channel's name in the file and its text for messages (``column 'P_head' (P1)``).
    units : dict of str to str
        The unit each of those channels was read in (the SI unit when none was given).
    rates : dict of str to float
        Sample rate, Hz, of each signal's channel resampled onto the time base.
    """

    path: Path
    data: pd.DataFrame
    metadata: dict[str, str]
    payload_kg: float | None
    extra_columns: tuple[str, ...]
    notices: tuple[str, ...]
    sample_time: float
    jitter: float
    channels: dict[str, tuple[str, str]] = dataclasses.field(default_factory=dict)
    units: dict[str, str] = dataclasses.field(default_factory=dict)
    rates: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Table:
    """A log as a reader parsed it, before the checks of :func:`checked_log`.

    ``frame``: one column per name, values as read (numbers or text); ``names``: the
    column names as in the file, ``bases`` and ``units`` as :func:`checked_columns`
    returns them; ``metadata``: the file's ``key = value`` metadata; ``payload_kg``: as
    :func:`payload_of` returns it (kg or None); ``notices``: the reader's notices (e.g.
    channels resampled); ``rates``: the rate (Hz) of each column resampled onto the time
    base.
    """

    frame: pd.DataFrame
    names: list[str]
    bases: list[str]
    units: dict[str, str | None]
    metadata: dict[str, str]
    payload_kg: float | None
    notices: tuple[str, ...] = ()
    rates: dict[str, float] = dataclasses.field(default_factory=dict)


def check_v_range(v_range: tuple[float, float]) -> tuple[float, float]:
    """``v_range`` as floats ``(low, high)``, V; ValueError unless ``low < high``."""
    v_low, v_high = (float(v) for v in v_range)
    if not v_low < v_high:
        raise ValueError(f"v_range must be (low, high) with low < high, got {v_range!r}")
    return v_low, v_high


def payload_of(src: Source, metadata: Mapping[str, str], where: Mapping[str, str]
               ) -> float | None:
    """The payload of metadata ``payload_kg``.

    Parameters
    ----------
    src : Source
        The file, for the message.
    metadata : mapping of str to str
        The metadata.
    where : mapping of str to str
        Each metadata key's place in the file (e.g. ``"line 3"``) for the message.

    Returns
    -------
    float or None
        The payload, kg; None when not given.

    Raises
    ------
    InputError
        The value is not a non-negative number.
    """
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
            where["payload_kg"],
            f"metadata payload_kg = {value!r} is not a non-negative number of kilograms",
        )
    return mass


def checked_columns(src: Source, fields: Sequence[str]
                    ) -> tuple[list[str], list[str], dict[str, str | None]]:
    """Check the column names of a log's header.

    Parameters
    ----------
    src : Source
        The file, for the messages.
    fields : sequence of str
        The column names as in the file (with their ``[unit]``).

    Returns
    -------
    names : list of str
        The stripped names.
    bases : list of str
        Their base names (without unit).
    units : dict of str to (str or None)
        The unit of each name (None: SI).

    Raises
    ------
    InputError
        A name is empty or malformed, a column repeated, a unit unknown, or a required
        column missing.
    """
    where = src.header
    names: list[str] = []
    bases: list[str] = []
    units: dict[str, str | None] = {}
    first_of: dict[str, str] = {}
    for i, field in enumerate(fields, start=1):
        name = field.strip()
        if not name:
            raise src.error(None, where, f"field {i} has no column name; {map_fix(src)}")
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
            f"missing required {plural(len(missing), 'column', numbered=False)}{hint}; "
            f"found: {', '.join(names)}; {map_fix(src)}",
        )
    return names, bases, units


def checked_log(src: Source, table: Table, *, drop_bad_rows: bool,
                v_range: tuple[float, float], vacuum_tolerance: float) -> RigLog:
    """Check a parsed log against the contract and convert it to SI units.

    ``src`` is the file (for the messages), ``table`` the parsed log; ``drop_bad_rows``,
    ``v_range`` (V, floats, see :func:`check_v_range`), ``vacuum_tolerance`` (Pa) and the
    result and errors are those of :func:`pvtool.identify.readers.read_log`.
    """
    frame, names, units = table.frame, table.names, table.units
    n_rows = len(frame)
    _check_row_count(src, n_rows)
    col_of = dict(zip(table.bases, names, strict=True))
    present = [c for c in COLUMNS if c in col_of]
    raw = {c: _numeric(frame[col_of[c]]) for c in present}
    keep = _bad_rows(src, raw, col_of, drop_bad_rows)
    extras = tuple(n for n, b in zip(names, table.bases, strict=True)
                   if b not in COLUMN_QUANTITIES)
    notices = [*table.notices, *_column_notices(extras, "Pt" in col_of)]
    if keep is not None:
        notices.append(_dropped_rows(src, n_rows, keep))
        raw = {c: v[keep] for c, v in raw.items()}
        rows = keep
    else:
        rows = np.arange(n_rows)
    si = {c: raw[c] * unit_factor(COLUMN_QUANTITIES[c], units[col_of[c]]) for c in present}
    sample_time, jitter, n_gaps = _check_time(src, si["t"], raw["t"], rows, col_of["t"],
                                              units)
    if n_gaps:
        notices.append(f"{plural(n_gaps, 'gap')} of up to {MAX_GAP_SAMPLES} missing samples "
                       "in the time stamps (dropped by the acquisition): the samples around "
                       "them are left out of the fits")
    if jitter > JITTER_NOTICE:
        notices.append(
            f"timing jitter: time steps deviate up to {100 * jitter:.3g}% from the median "
            f"sample time {sample_time:.6g} s"
        )
    for c in present:
        quantity = COLUMN_QUANTITIES[c]
        bounds = {"pressure": pressure_bounds(vacuum_tolerance), "voltage": v_range
                  }.get(quantity)
        if bounds is not None:
            check_range(src, si[c], raw[c], rows, col_of[c], units[col_of[c]], bounds,
                        quantity)
    for c in present:
        if COLUMN_QUANTITIES[c] == "pressure":
            note = vacuum_notice(src.column(col_of[c]), si[c], raw[c], units[col_of[c]],
                                 vacuum_tolerance)
            notices += [note] if note else []
    columns: dict[str, object] = {}
    for c in COLUMNS:
        columns[c] = si[c] if c in si else np.zeros(rows.size)
    for e in extras:
        columns[e] = frame[e].iloc[rows].reset_index(drop=True)
    read = [c for c in present if not col_of[c].endswith(CONSTANT)]
    return RigLog(path=src.path, data=pd.DataFrame(columns), metadata=table.metadata,
                  payload_kg=table.payload_kg, extra_columns=extras, notices=tuple(notices),
                  sample_time=sample_time, jitter=jitter,
                  channels={c: (col_of[c], src.column(col_of[c])) for c in read},
                  units={c: units[col_of[c]] or SI_UNITS[COLUMN_QUANTITIES[c]] for c in read},
                  rates={c: table.rates[col_of[c]] for c in present if col_of[c] in table.rates})


def _check_row_count(src: Source, n_rows: int) -> None:
    if n_rows == 0:
        raise src.error(None, src.header, "no data rows after the header")
    if n_rows < MIN_ROWS:
        raise src.error(
            None, src.rows(0, n_rows - 1), f"only {n_rows} data rows; at least {MIN_ROWS} needed"
        )


def _column_notices(extras: tuple[str, ...], has_pt: bool) -> list[str]:
    notices = []
    if extras:
        notices.append(
            f"kept and ignored {plural(len(extras), 'extra column')}: "
            + ", ".join(repr(e) for e in extras)
        )
    if not has_pt:
        notices.append("column Pt (tank pressure) missing: assumed 0 Pa gauge")
    return notices


def _dropped_rows(src: Source, n_rows: int, keep: NDArray[np.intp]) -> str:
    """The notice of the rows dropped; an error when too few rows are left."""
    n_dropped = n_rows - keep.size
    notice = (
        f"dropped {plural(n_dropped, 'row')} with missing or non-numeric values "
        f"({src.runs(np.setdiff1d(np.arange(n_rows), keep))}); "
        "the time steps across them are excluded from the jitter check"
    )
    if keep.size < MIN_ROWS:
        raise src.error(
            None,
            src.rows(0, n_rows - 1),
            f"only {keep.size} data rows left after dropping {n_dropped} bad rows; "
            f"at least {MIN_ROWS} needed",
        )
    return notice


def _numeric(column: pd.Series) -> NDArray[np.float64]:
    """Column values as float64; missing and non-numeric entries become NaN."""
    if column.dtype.kind in "fiu":
        return column.to_numpy(dtype=np.float64)
    return pd.to_numeric(column.astype("str"), errors="coerce").to_numpy(dtype=np.float64)


def _bad_rows(
    src: Source,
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
        f"{plural(last - first + 1, 'missing or non-numeric value')}; "
        f"{plural(n_bad, 'bad row')} in total (columns {', '.join(columns)}); "
        + ("use --drop-bad-rows to drop them" if n_bad < any_bad.size else "every row is "
           "bad: map the right channel (--columns map.toml), or write it as numbers")
    )
    raise src.error(col_of[column], src.rows(first, last), problem)


def _check_time(
    src: Source,
    t: NDArray[np.float64],
    t_raw: NDArray[np.float64],
    rows: NDArray[np.intp],
    name: str,
    units: dict[str, str | None],
) -> tuple[float, float, int]:
    """Check that ``t`` (s) strictly increases and is close to uniform; return (dt, jitter,
    number of gaps).

    Steps over rows dropped by ``--drop-bad-rows`` and gaps of a few missing samples
    (see :data:`MAX_GAP_SAMPLES`; the preprocessing leaves the samples around them out of
    the fits) are not counted as jitter."""
    unit = units[name] or SI_UNITS["time"]
    dt = np.diff(t)
    nonpos = dt <= 0.0
    if nonpos.any():
        k = int(np.argmax(nonpos))
        raise src.error(
            name,
            src.rows(int(rows[k + 1])),
            f"time not strictly increasing: {t_raw[k + 1]:.9g} {unit} after {t_raw[k]:.9g} "
            f"{unit} at data row {rows[k] + 1}; {plural(int(nonpos.sum()), 'such step')}",
        )
    steps = np.flatnonzero(np.diff(rows) == 1)
    if steps.size == 0:
        steps = np.arange(dt.size)
    median = float(np.median(dt[steps]))
    ratio = dt / median
    whole = np.round(ratio)
    gaps = (whole >= 2) & (whole <= MAX_GAP_SAMPLES + 1) & (np.abs(ratio - whole)
                                                             <= GAP_TOLERANCE)
    steps = steps[~gaps[steps]]
    dts = dt[steps]
    deviation = np.abs(dts - median) / median
    jitter = float(deviation.max()) if dts.size else 0.0
    if jitter > JITTER_ERROR:
        over = deviation > JITTER_ERROR
        k = int(steps[int(np.argmax(over))])
        factor = unit_factor("time", units[name])
        raise src.error(
            name,
            src.rows(int(rows[k + 1])),
            f"non-uniform sampling: time step {dt[k] / factor:.6g} {unit} vs median "
            f"{median / factor:.6g} {unit} (deviation {100 * deviation[np.argmax(over)]:.4g}% "
            f"> {100 * JITTER_ERROR:.0f}%); {plural(int(over.sum()), 'such step')}",
        )
    return median, jitter, int(gaps.sum())


def _run_end(mask: NDArray[np.bool_], first: int) -> int:
    """Last index of the run of True in ``mask`` that starts at ``first``."""
    after = np.flatnonzero(~mask[first:])
    return first + int(after[0]) - 1 if after.size else mask.size - 1

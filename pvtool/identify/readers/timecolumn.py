"""Time columns that are not seconds since the start of the log (docs/rig-logs.md,
"Formats"): date-times (a Parquet ``timestamp`` column, a TDMS time stamp channel, ISO
8601 text such as ``2026-03-01T10:00:00.001`` in a text log) and epoch seconds (Unix time,
a large number of seconds). Both become seconds from the first sample, with a notice
saying which was detected; text that is neither numbers nor date-times is an error that
names the column and the formats read (not the advice to drop every row as bad)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from pvtool.identify.readers.source import Source
from pvtool.identify.readers.units import unit_factor

EPOCH_RANGE = (1e8, 4e9)
"""First time stamps (s) read as epoch seconds: 1973-03-03 to 2096-10-02 in Unix time (the
lower end is more than three years of log)."""

#: Entries looked at to tell date-times from numbers.
_SAMPLE = 100


def seconds_of(src: Source, name: str, values: pd.Series | np.ndarray, unit: str | None,
               text_of: Callable[[], pd.Series] | None = None
               ) -> tuple[pd.Series | np.ndarray, str | None, str | None]:
    """The time column ``name`` as time since its first sample.

    Parameters
    ----------
    src : Source
        The file, for the messages.
    name : str
        The column (as the messages name it).
    values : Series or array
        Its values as read.
    unit : str or None
        Its unit (None: s).
    text_of : callable, optional
        The column as written (text), called only for epoch time stamps: written as
        decimals, they are then subtracted exactly (a float64 holds Unix time to 0.24 us
        only).

    Returns
    -------
    values : Series or array
        Date-times as seconds from the first sample, epoch time stamps less the first
        one, other values as given.
    unit : str or None
        ``"s"`` for date-times, else ``unit``.
    notice : str or None
        What was detected (None: neither).

    Raises
    ------
    InputError
        Text of which no entry is a number or an ISO 8601 date-time.
    """
    series = values if isinstance(values, pd.Series) else pd.Series(values)
    if pd.api.types.is_datetime64_any_dtype(series.dtype):
        return _from_datetimes(src, name, pd.to_datetime(series, utc=True), "date-times")
    if series.dtype.kind in "fiu":
        return _from_epoch(src, name, values, unit, text_of)
    if series.dtype.kind == "b":
        return values, unit, None
    text = series.dropna().astype(str).str.strip()
    text = text[text != ""].iloc[:_SAMPLE]
    if text.empty or pd.to_numeric(text, errors="coerce").notna().any():
        return values, unit, None
    if pd.to_datetime(text, format="ISO8601", errors="coerce", utc=True).isna().all():
        raise src.error(name, src.rows(int(text.index[0])),
                        f"time stamps that are neither numbers nor ISO 8601 date-times "
                        f"(first {text.iloc[0]!r}); give the time in seconds (or ms, with "
                        "its unit) or as date-times such as 2026-03-01T10:00:00.001")
    text = series.astype("string").str.strip()
    stamps = pd.to_datetime(text, format="ISO8601", errors="coerce", utc=True)
    return _from_datetimes(src, name, stamps, "ISO 8601 date-times", text)


def _from_datetimes(src: Source, name: str, stamps: pd.Series, what: str,
                    text: pd.Series | None = None) -> tuple[np.ndarray, str, str]:
    """Seconds from the first valid of the date-times ``stamps`` (``text``: as written)."""
    valid = stamps.notna().to_numpy()
    if not valid.any():  # all NaN: the row checks say so
        return np.full(valid.size, np.nan), "s", None
    k = int(np.argmax(valid))
    first = stamps.iloc[k]
    seconds = ((stamps - first) / pd.Timedelta(1, "s")).to_numpy(dtype=np.float64,
                                                                 na_value=np.nan)
    shown = str(text.iloc[k]) if text is not None else _iso(first)
    return seconds, "s", (f"{src.column(name)}: {what} (first {shown}) read as seconds "
                          "from the first sample")


def _from_epoch(src: Source, name: str, values: pd.Series | np.ndarray, unit: str | None,
                text_of: Callable[[], pd.Series] | None
                ) -> tuple[pd.Series | np.ndarray, str | None, str | None]:
    raw = np.asarray(values, dtype=np.float64)
    finite = np.flatnonzero(np.isfinite(raw))
    if finite.size == 0:
        return values, unit, None
    first = float(raw[finite[0]])
    seconds = first * unit_factor("time", unit)
    if not EPOCH_RANGE[0] <= seconds < EPOCH_RANGE[1]:
        return values, unit, None
    when = _iso(pd.Timestamp(seconds, unit="s", tz="UTC")) + " UTC"
    shown = f"{first:.17g}" + (f" {unit}" if unit else " s")
    exact = None if text_of is None else _decimal_difference(text_of(), raw)
    return (raw - first if exact is None else exact), unit, (
        f"{src.column(name)}: epoch time stamps (first {shown}, {when}) read as time from "
        "the first sample")


def _decimal_difference(text: pd.Series, raw: np.ndarray) -> np.ndarray | None:
    """The decimal numbers ``text`` less the first, exact to the digits written: the
    integer and the fractional parts apart. None when a number of ``raw`` (the values as
    parsed) is not written as plain digits (a sign, an exponent)."""
    parts = text.astype("string").str.strip().str.extract(r"^\+?(\d+)(?:[.,](\d*))?$")
    finite = np.isfinite(raw)
    whole = pd.to_numeric(parts[0], errors="coerce").to_numpy(dtype=np.float64,
                                                               na_value=np.nan)
    if whole.size != raw.size or np.isnan(whole[finite]).any():
        return None
    frac = pd.to_numeric("0." + parts[1].fillna("0"), errors="coerce").to_numpy(
        dtype=np.float64, na_value=np.nan)
    k = int(np.flatnonzero(finite)[0])
    return np.where(finite, (whole - whole[k]) + (frac - frac[k]), np.nan)


def _iso(stamp: pd.Timestamp) -> str:
    """``2026-03-01T10:00:00.001``: a time stamp (UTC) to the millisecond."""
    return stamp.tz_convert("UTC").strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]

"""From a file's channels to the :class:`~pvtool.identify.readers.riglog.Table` that
:func:`~pvtool.identify.readers.riglog.checked_log` checks, the same way for every format.

:func:`resolve` works on the channel names alone (so a text reader can refuse a bad
header before it reads the body): without a channel map the channels are pvtool's
columns by name (``P1[bar]``); with one, each signal is the channel the map names (or a
constant), and signals the map leaves out fall back to a channel of that name. A unit
comes from the map, else from the file (a units row, a channel property, ``[unit]`` in
the name), else it is pvtool's default. :func:`select` then takes the values, applies the
calibration, puts channels with their own time axes on one time base
(:mod:`~pvtool.identify.readers.timebase`) and returns the table.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pandas as pd

from pvtool.errors import InputError
from pvtool.identify.readers.channelmap import ChannelMap, ChannelSpec
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import (
    COLUMNS,
    CONSTANT,
    REQUIRED_COLUMNS,
    RigLog,
    Table,
    check_v_range,
    checked_columns,
    checked_log,
    payload_of,
)
from pvtool.identify.readers.source import Source
from pvtool.identify.readers.timebase import on_common_time
from pvtool.identify.readers.timecolumn import seconds_of
from pvtool.identify.readers.units import COLUMN_QUANTITIES, parse_column_name, unit_factor

TIME_BASE = "t"
"""Name of the time column made from the channels' time axes when no channel is ``t``."""

LISTED = 40
"""Most channel names listed in a message."""


@dataclass
class FileChannels:
    """What a reader found: channel names in file order, each channel's unit as the file
    gives it (None: none; ``unit_where`` says where, e.g. ``"units row (line 4)"``), and
    the time axis (s) of channels that have their own; ``time_name`` is the channel that
    is the time axis itself (e.g. ControlDesk's ``X``), taken as ``t`` when no channel is
    named or mapped ``t``; ``notices``: the reader's (e.g. variables that are not
    channels); ``text_of``: a channel's values as written (text logs), for time stamps
    read exactly."""

    names: list[str]
    units: dict[str, str | None] = field(default_factory=dict)
    unit_where: str = "the file"
    times: dict[str, np.ndarray] = field(default_factory=dict)
    time_name: str | None = None
    notices: list[str] = field(default_factory=list)
    text_of: Callable[[str], pd.Series] | None = None


@dataclass(frozen=True)
class Selection:
    """The columns of the table: ``names`` (file channels, constants' labels, the time
    base), their pvtool ``bases`` and ``units``, the map entry of each mapped name and
    the file channel each name reads."""

    names: list[str]
    bases: list[str]
    units: dict[str, str | None]
    specs: dict[str, ChannelSpec]
    channel_of: dict[str, str]


def resolve(src: Source, found: FileChannels, chmap: ChannelMap | None) -> Selection:
    """Choose the file's channel of each signal (see the module docstring); InputError
    naming the map key, the channel and the channels the file has."""
    if chmap is None:
        return _resolve_by_name(src, found)
    names, bases, units, specs, channel_of = [], [], {}, {}, {}
    for signal in COLUMNS:
        spec = chmap.entries.get(signal)
        if spec is None:
            name = next((c for c in found.names if _base(c) == signal), None)
            if name is None and signal == "t" and found.times:
                name = found.time_name or TIME_BASE
            elif name is None and signal in REQUIRED_COLUMNS:
                raise src.error(None, None, f"no channel for {signal}: {chmap.path.name} has "
                                f"no columns.{signal} and the file no channel {signal!r}; "
                                f"the file's channels: {_listing(found.names)}")
            elif name is None:
                continue
            spec = ChannelSpec(signal, name if name in found.names else None)
            unit = _file_unit(src, found, name, signal) if name in found.names else None
        elif spec.value is not None:
            name, unit = f"{signal} = {spec.value:g}{CONSTANT}", None
        else:
            name = spec.channel
            if name not in found.names:
                raise src.error(None, None, _missing_channel(chmap, spec, found.names))
            unit = spec.unit or _file_unit(src, found, name, signal)
        names.append(name)
        bases.append(signal)
        units[name] = unit
        specs[name] = spec
        if spec.channel is not None:
            channel_of[name] = spec.channel
            src.signals[name] = signal
    for extra in found.names:
        if extra not in channel_of:
            names.append(extra)
            bases.append(extra if extra not in COLUMN_QUANTITIES else f"{extra} (not mapped)")
            units[extra] = found.units.get(extra)
            channel_of[extra] = extra
    return Selection(names, bases, units, specs, channel_of)


def select(src: Source, sel: Selection, values: Mapping[str, pd.Series | np.ndarray],
           found: FileChannels) -> tuple[pd.DataFrame, list[str]]:
    """The table's frame (one column per ``sel.names``, calibrated; ``attrs["rates"]``:
    the rate, Hz, of each channel resampled onto the time base) and the notices of the
    time column read from date-times or epoch seconds and of the resampling
    (``sel.units`` then gives the time column's unit after the conversion)."""
    channels = {n: values[c] for n, c in sel.channel_of.items()}
    notices = []
    rates: dict[str, float] = {}
    t_name = next((n for n in sel.names if n in channels and n in sel.specs
                   and sel.specs[n].signal == "t"), None)
    if t_name is not None:
        text_of = None if found.text_of is None else partial(found.text_of,
                                                             sel.channel_of[t_name])
        channels[t_name], sel.units[t_name], note = seconds_of(src, t_name, channels[t_name],
                                                               sel.units[t_name], text_of)
        notices += [note] if note else []
    if found.times:
        numeric = {n: _as_numbers(src, n, v) for n, v in channels.items()
                   if n in sel.specs or sel.channel_of[n] in found.times}
        times = {n: found.times[sel.channel_of[n]] for n in numeric
                 if sel.channel_of[n] in found.times}
        held = {n for n in numeric if n in sel.specs
                and COLUMN_QUANTITIES.get(sel.specs[n].signal) == "voltage"}
        on_base, base, notice, rates = on_common_time(src, numeric, times, held)
        notices += [notice] if notice else []
        channels = {n: on_base[n] for n in on_base}
        if TIME_BASE in sel.names and TIME_BASE not in sel.channel_of:
            channels[TIME_BASE] = base
    n_rows = len(next(iter(channels.values())))
    for name, v in channels.items():
        if len(v) != n_rows:
            first = next(iter(channels))
            raise src.error(name, None, f"{len(v)} samples but channel {first!r} has "
                            f"{n_rows} (and neither has a time axis)")
    columns: dict[str, object] = {}
    for name in sel.names:
        spec = sel.specs.get(name)
        if spec is not None and spec.value is not None:
            columns[name] = np.full(n_rows, spec.value)
        elif spec is not None and (spec.scale != 1.0 or spec.offset != 0.0):
            columns[name] = _as_numbers(src, name, channels[name], strict=False) \
                * spec.scale + spec.offset
        elif name in channels:
            columns[name] = channels[name]
    frame = pd.DataFrame(columns)
    frame.attrs["rates"] = rates
    return frame, notices


def checked_channels(src: Source, found: FileChannels,
                     values: Mapping[str, pd.Series | np.ndarray], chmap: ChannelMap | None,
                     options: ReadOptions, metadata: dict[str, str]) -> RigLog:
    """The checked log of a binary file's channels (``metadata``: the file's properties,
    ``payload_kg`` among them)."""
    sel = resolve(src, found, chmap)
    frame, notices = select(src, sel, values, found)
    payload = payload_of(src, metadata, {k: "file properties" for k in metadata})
    table = table_of(src, sel, frame, metadata, payload, found.notices + notices)
    return checked_log(src, table, drop_bad_rows=options.drop_bad_rows,
                       v_range=check_v_range(options.v_range),
                       vacuum_tolerance=options.vacuum_tolerance)


def table_of(src: Source, sel: Selection, frame: pd.DataFrame, metadata: dict[str, str],
             payload_kg: float | None, notices: Sequence[str] = ()) -> Table:
    """The :class:`Table` of a selection and its frame."""
    names = [n for n in sel.names if n in frame.columns]
    bases = [b for n, b in zip(sel.names, sel.bases, strict=True) if n in frame.columns]
    return Table(frame=frame, names=names, bases=bases,
                 units={n: sel.units[n] for n in names}, metadata=metadata,
                 payload_kg=payload_kg, notices=tuple(notices),
                 rates=dict(frame.attrs.get("rates", {})))


def _resolve_by_name(src: Source, found: FileChannels) -> Selection:
    fields = list(found.names)
    time_of: dict[str, str] = {}
    if found.times and not any(_base(c) == "t" for c in fields):
        if found.time_name is not None:
            fields.remove(found.time_name)
            time_of[TIME_BASE] = found.time_name
        fields.append(TIME_BASE)
    names, bases, units = checked_columns(src, fields)
    in_file = set(found.names)  # a set: a header of many fields must not be quadratic
    for name, base in zip(names, bases, strict=True):
        if name in in_file and units[name] is None:
            units[name] = _file_unit(src, found, name, base)
        elif found.units.get(name) not in (None, units[name]):
            raise src.error(name, src.header, f"unit [{units[name]}] in the name but "
                            f"{found.units[name]!r} in {found.unit_where}")
    channel_of = {n: n for n in names if n in in_file} | time_of
    specs = {n: ChannelSpec(b, n) for n, b in zip(names, bases, strict=True)
             if b in COLUMN_QUANTITIES and n in in_file}
    if TIME_BASE in names and TIME_BASE not in in_file:
        specs[TIME_BASE] = ChannelSpec("t", time_of.get(TIME_BASE))
    return Selection(names, bases, units, specs, channel_of)


def _file_unit(src: Source, found: FileChannels, name: str, signal: str) -> str | None:
    """The unit the file gives channel ``name`` (its units entry, else ``[unit]`` in its
    name), checked against ``signal``'s quantity."""
    unit = found.units.get(name)
    if unit is None:
        try:
            unit = parse_column_name(name)[1]
        except InputError:
            unit = None
    quantity = COLUMN_QUANTITIES.get(signal)
    if unit is not None and quantity is not None:
        try:
            unit_factor(quantity, unit)
        except InputError as err:
            where = found.unit_where if found.units.get(name) else src.header
            raise src.error(name, where, f"{err}; give the unit in the channel map "
                            "(unit = ...) if the file's is wrong") from None
    return unit


def _base(name: str) -> str:
    try:
        return parse_column_name(name)[0]
    except InputError:
        return name


def _missing_channel(chmap: ChannelMap, spec: ChannelSpec, names: list[str]) -> str:
    close = difflib.get_close_matches(spec.channel or "", names, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return (f"columns.{spec.signal} of {chmap.path.name}: channel {spec.channel!r} not in "
            f"the file{hint}; the file's channels: {_listing(names)}")


def _listing(names: Sequence[str]) -> str:
    shown = ", ".join(repr(n) for n in names[:LISTED])
    more = len(names) - LISTED
    return shown + (f" and {more} more" if more > 0 else "") if names else "none"


def _as_numbers(src: Source, name: str, values: pd.Series | np.ndarray,
                strict: bool = True) -> np.ndarray:
    """``values`` as float64; text becomes NaN (``strict``: an error naming the channel)."""
    if isinstance(values, np.ndarray) and values.dtype.kind in "fiub":
        return values.astype(np.float64, copy=False)
    series = pd.Series(values)
    if series.dtype.kind in "fiub":
        return series.to_numpy(dtype=np.float64)
    out = pd.to_numeric(series.astype("str"), errors="coerce").to_numpy(dtype=np.float64)
    if strict and np.isnan(out).all():
        raise src.error(name, None, "not a numeric channel")
    return out

"""Channel maps: which channel of a log file is which pvtool signal (docs/rig-logs.md,
"Channel maps").

A channel map is a TOML file given with ``--columns MAP.toml`` or found as
``columns.toml`` beside the log::

    [columns]                      # pvtool signal = channel of the file
    t  = { channel = "Time", unit = "s" }
    q2 = { channel = "BoomAngle", unit = "deg", scale = 1.0, offset = 0.0 }
    P1 = { channel = "Boom_P_head", unit = "bar" }
    Pt = { value = 0.0 }           # a constant, in SI (Pa)

    [format]                       # optional: overrides what the reader detects
    separator = ";"                # "," ";" "\\t"
    decimal = ","                  # "." ","
    encoding = "cp1252"            # any Python codec name (default: detected)

The value in SI is ``raw * scale + offset`` (in the channel's unit) converted from
``unit``; a channel without ``unit`` takes the unit the file gives (a units row, a
channel property) or pvtool's default. It plays the role of pvlib's ``VARIABLE_MAP``:
every reader resolves it the same way (:mod:`~pvtool.identify.readers.channels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pvtool.errors import InputError
from pvtool.identify.readers.units import COLUMN_QUANTITIES, unit_factor
from pvtool.tomlfile import read_toml

MAP_NAME = "columns.toml"
"""File name of a channel map found beside a log."""

SEPARATORS = {",": ",", ";": ";", "\t": "\t", "tab": "\t"}
"""Accepted ``[format] separator`` values and the separator each means."""

DECIMALS = (".", ",")
"""Accepted decimal marks."""

_ENTRY_KEYS = ("channel", "unit", "scale", "offset", "value")


@dataclass(frozen=True)
class ChannelSpec:
    """One ``[columns]`` entry: the signal's channel (or constant ``value`` in SI), its
    unit (None: the file's or pvtool's default) and calibration ``raw * scale + offset``."""

    signal: str
    channel: str | None
    unit: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    value: float | None = None


@dataclass(frozen=True)
class ChannelMap:
    """A channel map file: its entries by signal and its ``[format]`` overrides (the text
    encoding as given, a name Python's codecs know)."""

    path: Path
    entries: dict[str, ChannelSpec]
    separator: str | None = None
    decimal: str | None = None
    encoding: str | None = None


def find_channel_map(log: Path, given: Path | None) -> ChannelMap | None:
    """The map ``given`` (``--columns``), else ``columns.toml`` beside ``log``, else None."""
    if given is not None:
        return load_channel_map(given)
    beside = log.parent / MAP_NAME
    return load_channel_map(beside) if beside.is_file() else None


def load_channel_map(path: Path) -> ChannelMap:
    """Read and check a channel map; InputError naming the file and the key."""
    path = Path(path)
    doc = read_toml(path)
    src = str(path)
    unknown = sorted(set(doc) - {"columns", "format"})
    if unknown:
        raise InputError(f"{src}: unknown table [{unknown[0]}] (a channel map has [columns] "
                         "and [format])")
    columns = doc.get("columns", {})
    if not isinstance(columns, dict) or not columns:
        raise InputError(f"{src}: [columns] must be a table of pvtool signals, e.g. "
                         "P1 = { channel = \"Boom_P_head\", unit = \"bar\" }")
    entries = {signal: _entry(src, signal, spec) for signal, spec in columns.items()}
    used: dict[str, str] = {}
    for e in entries.values():
        if e.channel is not None and e.channel in used:
            raise InputError(f"{src}: columns.{used[e.channel]} and columns.{e.signal} both "
                             f"use channel {e.channel!r}")
        if e.channel is not None:
            used[e.channel] = e.signal
    separator, decimal, encoding = _format(src, doc.get("format", {}))
    return ChannelMap(path=path, entries=entries, separator=separator, decimal=decimal,
                      encoding=encoding)


def check_dialect(src: str, separator: str | None, decimal: str | None
                  ) -> tuple[str | None, str | None]:
    """``separator`` and ``decimal`` checked (``src``: where they come from, for the
    message); ``"tab"`` means a tab."""
    if separator is not None and separator not in SEPARATORS:
        raise InputError(f"{src}: separator {separator!r} is not one of ',', ';', tab")
    if decimal is not None and decimal not in DECIMALS:
        raise InputError(f"{src}: decimal mark {decimal!r} is not '.' or ','")
    sep = SEPARATORS[separator] if separator is not None else None
    if sep == "," and decimal == ",":
        raise InputError(f"{src}: separator and decimal mark cannot both be ','")
    return sep, decimal


def _format(src: str, table: Any) -> tuple[str | None, str | None, str | None]:
    if not isinstance(table, dict):
        raise InputError(f"{src}: [format] must be a table")
    unknown = sorted(set(table) - {"separator", "decimal", "encoding"})
    if unknown:
        raise InputError(f"{src}: unknown key format.{unknown[0]} (known: separator, "
                         "decimal, encoding)")
    for key in ("separator", "decimal", "encoding"):
        if key in table and not isinstance(table[key], str):
            raise InputError(f"{src}: format.{key} must be a string")
    sep, decimal = check_dialect(f"{src}: format", table.get("separator"),
                                 table.get("decimal"))
    return sep, decimal, check_encoding(f"{src}: format.encoding", table.get("encoding"))


def check_encoding(src: str, encoding: str | None) -> str | None:
    """``encoding`` when Python knows it as a text encoding (``src``: where it comes from,
    for the message)."""
    if encoding is None:
        return None
    try:
        "".encode(encoding)  # LookupError also for codecs that are not text encodings
    except LookupError:
        raise InputError(f"{src}: unknown text encoding {encoding!r} (e.g. \"utf-8\", "
                         "\"cp1252\", \"latin-1\", \"utf-16\")") from None
    return encoding


def _entry(src: str, signal: str, spec: Any) -> ChannelSpec:
    key = f"columns.{signal}"
    if signal not in COLUMN_QUANTITIES:
        raise InputError(f"{src}: {key}: unknown signal {signal!r}; pvtool's signals: "
                         + ", ".join(COLUMN_QUANTITIES))
    if not isinstance(spec, dict):
        raise InputError(f"{src}: {key} must be an inline table such as "
                         "{ channel = \"NAME\", unit = \"bar\" }")
    unknown = sorted(set(spec) - set(_ENTRY_KEYS))
    if unknown:
        raise InputError(f"{src}: unknown key {key}.{unknown[0]} (known: "
                         + ", ".join(_ENTRY_KEYS) + ")")
    if ("channel" in spec) == ("value" in spec):
        raise InputError(f"{src}: {key} needs either channel = \"NAME\" or value = NUMBER "
                         "(a constant in SI units)")
    if "value" in spec:
        if signal == "t":
            raise InputError(f"{src}: columns.t cannot be a constant")
        if set(spec) != {"value"}:
            raise InputError(f"{src}: {key}: a constant value (SI) takes no unit, scale or "
                             "offset")
        return ChannelSpec(signal, None, value=_number(src, f"{key}.value", spec["value"]))
    channel, unit = spec["channel"], spec.get("unit")
    if not isinstance(channel, str):
        raise InputError(f"{src}: {key}.channel must be a string")
    if not channel.strip():
        raise InputError(f"{src}: {key}.channel is empty: give the channel of the log that "
                         f"holds {signal} (pvtool columns LOG lists them)")
    if unit is not None:
        if not isinstance(unit, str):
            raise InputError(f"{src}: {key}.unit must be a string")
        try:
            unit_factor(COLUMN_QUANTITIES[signal], unit)
        except InputError as err:
            raise InputError(f"{src}: {key}.unit: {err}") from None
    scale = _number(src, f"{key}.scale", spec.get("scale", 1.0))
    if scale == 0.0:
        raise InputError(f"{src}: {key}.scale must not be 0")
    return ChannelSpec(signal, channel.strip(), unit, scale,
                       _number(src, f"{key}.offset", spec.get("offset", 0.0)))


def _number(src: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{src}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{src}: {key} must be finite, got {value!r}")
    return float(value)

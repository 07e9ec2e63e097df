"""The one TOML reader and writer of pvtool (rig, model, trajectory and gains files).

Reading is :mod:`tomllib` with one-line errors naming the file, of a regular file of at
most :data:`~pvtool.fileio.TOML_LIMIT` bytes (:func:`~pvtool.fileio.read_input`). Writing
is done here rather than with a generic dumper because pvtool's files carry a comment
with the unit of every value (from the ``unit`` and ``doc`` metadata of the dataclass
fields): a rig file is meant to be read and edited by engineers. Floats are written with
``repr`` (shortest round-trip form), so a file read back gives the same numbers bit for
bit.
"""

from __future__ import annotations

import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from pvtool.errors import InputError
from pvtool.fileio import TOML_LIMIT, read_input

#: The UTF-8 byte order mark, stripped from the start of a TOML file.
UTF8_BOM = b"\xef\xbb\xbf"


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file (a UTF-8 byte order mark at its start is skipped); a missing,
    special (FIFO, device), too large or malformed file is a one-line ``InputError``."""
    path = Path(path)
    raw = read_input(path, "TOML", TOML_LIMIT)
    if raw.startswith(UTF8_BOM):  # editors on Windows write one; TOML has no use for it
        raw = raw[len(UTF8_BOM):]
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: invalid TOML: {err}") from None
    except RecursionError:  # arrays or inline tables nested thousands deep
        raise InputError(f"{path}: invalid TOML: nested too deeply to read") from None


def toml_string(text: str) -> str:
    """A TOML basic string: backslash, quote and control characters escaped."""
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(x: Any) -> str:
    """One value as TOML text: booleans, integers, floats (``nan``/``inf`` included),
    strings, lists/tuples and inline tables (dicts)."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, str):
        return toml_string(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in x) + "]"
    if isinstance(x, Mapping):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in x.items()) + "}"
    try:
        f = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"cannot write {type(x).__name__} to TOML") from None
    if math.isnan(f):
        return "nan"
    if math.isinf(f):
        return "inf" if f > 0 else "-inf"
    return repr(f)


def _number_text(x: Any) -> str:
    """A dataclass field value: numbers as floats (a rig file's numbers are all floats)."""
    if isinstance(x, str | bool):
        return toml_value(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_number_text(v) for v in x) + "]"
    return repr(float(x))


def dataclass_lines(obj: Any) -> list[str]:
    """``key = value  # unit, doc`` lines of a (frozen) dataclass's fields, with the unit
    and description taken from each field's ``metadata``; a field typed ``int`` is
    written as a whole number, every other number as a float."""
    lines = []
    for f in fields(obj):
        unit = f.metadata.get("unit", "")
        doc = f.metadata.get("doc", "")
        comment = f"  # {unit}" + (f", {doc}" if doc else "") if unit else ""
        value = getattr(obj, f.name)
        text = str(int(value)) if f.type in (int, "int") else _number_text(value)
        lines.append(f"{f.name} = {text}{comment}")
    return lines


def table_lines(name: str, table: Mapping[str, Any]) -> list[str]:
    """Lines of ``[name]`` with its values (a list of dicts as an array of inline tables,
    one per line), then its sub-tables of tables as ``[name.key.sub]``, and a blank line
    after each table."""
    lines = [f"[{name}]"]
    subs = []
    for key, value in table.items():
        if isinstance(value, Mapping) and value and all(isinstance(v, Mapping)
                                                        for v in value.values()):
            subs.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            lines.append(f"{key} = [")
            lines += [f"    {toml_value(v)}," for v in value]
            lines.append("]")
        else:
            lines.append(f"{key} = {toml_value(value)}")
    lines.append("")
    for key, sub in subs:
        for k2, v2 in sub.items():
            lines += table_lines(f"{name}.{key}.{k2}", v2)
    return lines

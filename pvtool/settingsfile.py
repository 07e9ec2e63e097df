"""Settings files: a settings dataclass of parts (each a frozen dataclass of numbers,
switches and tuples of numbers) as TOML, written complete with units and read back with
checks.

Layout: a head table ``[HEAD]`` with the file's ``format``, then one table per part,
with the part's fields (a comment with the unit and meaning after each, from the fields'
metadata). A file may give only some keys: the others keep their defaults. Unknown
tables or keys, wrong types and wrong lengths are one-line ``InputError`` naming the file
and the key. The gains file of the controllers (:mod:`pvtool.control.gainsfile`) and the
identification's settings file (:mod:`pvtool.identify.settings`) are such files.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, TypeVar

from pvtool.errors import InputError, check_format
from pvtool.tomlfile import dataclass_lines

S = TypeVar("S")


def setting(default: Any, unit: str, doc: str) -> Any:
    """A settings field with its default, unit and meaning (the metadata the settings
    file writes beside each value)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


def settings_text(settings: Any, head: str, fmt: int, title: str) -> str:
    """The complete settings file of ``settings``: the comment ``title``, ``[head]``
    with its format ``fmt``, then every part with every field and its unit."""
    out = [f"# {title}", f"[{head}]", f"format = {fmt}  # file layout version", ""]
    for f in dataclasses.fields(settings):
        out += [f"[{f.name}]", *dataclass_lines(getattr(settings, f.name)), ""]
    return "\n".join(out)


def _value(src: str, key: str, value: Any, default: Any) -> Any:
    """``value`` checked against the type of the field's ``default``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"{src}: {key} must be true or false, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list) or len(value) != len(default):
            raise InputError(f"{src}: {key} must be a list of {len(default)} numbers, got "
                             f"{value!r}")
        return tuple(_value(src, f"{key}[{i}]", v, d)
                     for i, (v, d) in enumerate(zip(value, default, strict=True)))
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{src}: {key} must be a whole number, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{src}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{src}: {key} must be finite, got {value!r}")
    return float(value)


def settings_from_dict(doc: dict[str, Any], default: S, head: str, fmt: int, src: str) -> S:
    """``default`` with the values of the parsed settings file ``doc`` (module
    docstring); ``head``: the head table's name, ``fmt``: the layout version read."""
    parts = tuple(f.name for f in dataclasses.fields(default))
    unknown = sorted(set(doc) - {head, *parts})
    if unknown:
        raise InputError(f"{src}: unknown table [{unknown[0]}] (expected "
                         f"{', '.join(f'[{p}]' for p in parts)})")
    table_head = doc.get(head, {})
    if not isinstance(table_head, dict) or sorted(set(table_head) - {"format"}):
        raise InputError(f"{src}: [{head}] holds only 'format'")
    check_format(src, f"{head}.format", table_head.get("format", fmt), fmt)
    out = {}
    for name in parts:
        table = doc.get(name, {})
        if not isinstance(table, dict):
            raise InputError(f"{src}: [{name}] must be a table")
        base = getattr(default, name)
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        extra = sorted(set(table) - set(fields))
        if extra:
            raise InputError(f"{src}: unknown key {name}.{extra[0]}; {name} has "
                             f"{', '.join(fields)}")
        out[name] = dataclasses.replace(base, **{
            k: _value(src, f"{name}.{k}", v, fields[k]) for k, v in table.items()})
    return dataclasses.replace(default, **out)

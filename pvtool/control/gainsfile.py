"""Gains files: the controller settings (:class:`~pvtool.control.settings.ControllerSettings`)
as TOML, read by ``pvtool simulate --gains FILE`` and printed, complete with units and
defaults, by ``pvtool simulate --print-gains``.

Layout: ``[gains]`` with the file's ``format``, then one table per part, ``[arc]``,
``[regulator]``, ``[modes]``, ``[valve_level]``, with the fields of the dataclasses (a
comment with the unit and meaning after each). A file may give only some keys: the others
keep their defaults. Unknown tables or keys, wrong types and wrong lengths are one-line
``InputError`` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from pvtool.control.settings import ControllerSettings, settings_problem
from pvtool.errors import InputError, check_format
from pvtool.tomlfile import dataclass_lines, read_toml

#: Layout version of gains files written by this pvtool.
GAINS_FORMAT = 1
_PARTS = tuple(f.name for f in dataclasses.fields(ControllerSettings))


def settings_toml(settings: ControllerSettings) -> str:
    """The complete gains file of ``settings`` (every field, with its unit)."""
    out = ["# pvtool controller settings (pvtool simulate --gains FILE), SI units",
           "[gains]", f"format = {GAINS_FORMAT}  # file layout version", ""]
    for name in _PARTS:
        out += [f"[{name}]", *dataclass_lines(getattr(settings, name)), ""]
    return "\n".join(out)


def settings_record(settings: ControllerSettings) -> dict[str, Any]:
    """The settings as a JSON-ready document (for metrics.json)."""
    doc = dataclasses.asdict(settings)
    return {part: {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
            for part, d in doc.items()}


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
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{src}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{src}: {key} must be finite, got {value!r}")
    return float(value)


def settings_from_dict(doc: dict[str, Any], src: str = "<gains>") -> ControllerSettings:
    """Build and check :class:`ControllerSettings` from a parsed gains file."""
    unknown = sorted(set(doc) - {"gains", *_PARTS})
    if unknown:
        raise InputError(f"{src}: unknown table [{unknown[0]}] (expected "
                         f"{', '.join(f'[{p}]' for p in _PARTS)})")
    head = doc.get("gains", {})
    if not isinstance(head, dict) or sorted(set(head) - {"format"}):
        raise InputError(f"{src}: [gains] holds only 'format'")
    check_format(src, "gains.format", head.get("format", GAINS_FORMAT), GAINS_FORMAT)
    default = ControllerSettings()
    parts = {}
    for name in _PARTS:
        table = doc.get(name, {})
        if not isinstance(table, dict):
            raise InputError(f"{src}: [{name}] must be a table")
        base = getattr(default, name)
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        extra = sorted(set(table) - set(fields))
        if extra:
            raise InputError(f"{src}: unknown key {name}.{extra[0]}; {name} has "
                             f"{', '.join(fields)}")
        parts[name] = dataclasses.replace(base, **{
            k: _value(src, f"{name}.{k}", v, fields[k]) for k, v in table.items()})
    settings = ControllerSettings(**parts)
    problem = settings_problem(settings)
    if problem:
        raise InputError(f"{src}: {problem}")
    return settings


def load_settings(path: str | Path) -> ControllerSettings:
    """Read a gains file (see the module docstring)."""
    return settings_from_dict(read_toml(path), str(path))

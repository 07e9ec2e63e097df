"""Gains files: the controller settings (:class:`~pvtool.control.settings.ControllerSettings`)
as TOML, read by ``pvtool simulate --gains FILE`` and printed, complete with units and
defaults, by ``pvtool simulate --print-gains``.

Layout: ``[gains]`` with the file's ``format``, then one table per part, ``[arc]``,
``[regulator]``, ``[modes]``, ``[valve_level]``, ``[pump]``, with the fields of the
dataclasses (a comment with the unit and meaning after each). A file may give only some
keys: the others keep their defaults. Unknown tables or keys, wrong types and wrong
lengths are one-line ``InputError`` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from pvtool.control.settings import ControllerSettings, settings_problem
from pvtool.errors import InputError
from pvtool.settingsfile import settings_from_dict as parse_settings
from pvtool.settingsfile import settings_text
from pvtool.tomlfile import read_toml

#: Layout version of gains files written by this pvtool.
GAINS_FORMAT = 1


def settings_toml(settings: ControllerSettings) -> str:
    """The complete gains file of ``settings`` (every field, with its unit)."""
    return settings_text(settings, "gains", GAINS_FORMAT,
                         "pvtool controller settings (pvtool simulate --gains FILE), SI units")


def default_toml() -> str:
    """The gains file of the default settings (``pvtool simulate --print-gains``)."""
    return settings_toml(ControllerSettings())


def settings_record(settings: ControllerSettings) -> dict[str, Any]:
    """The settings as a JSON-ready document (for metrics.json)."""
    doc = dataclasses.asdict(settings)
    return {part: {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
            for part, d in doc.items()}


def settings_from_dict(doc: dict[str, Any], src: str = "<gains>") -> ControllerSettings:
    """Build and check :class:`ControllerSettings` from a parsed gains file."""
    settings = parse_settings(doc, ControllerSettings(), "gains", GAINS_FORMAT, src)
    problem = settings_problem(settings)
    if problem:
        raise InputError(f"{src}: {problem}")
    return settings


def load_settings(path: str | Path) -> ControllerSettings:
    """Read a gains file (see the module docstring)."""
    return settings_from_dict(read_toml(path), str(path))

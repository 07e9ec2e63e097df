"""Error types that the command line maps to exit codes.

``InputError`` (exit code 2) is for anything the user gave that is wrong: a file, a key,
a column, a row. ``NumericalError`` (exit code 1) is for a simulation or fit that fails
numerically, e.g. a diverging closed loop. ``WriteError`` (exit code 1) is for an output
the machine cannot take, e.g. a full disk.
"""


from typing import Any


class PvtoolError(Exception):
    """Base class of pvtool's user-facing errors; ``str(err)`` is one line."""

    exit_code = 1


class InputError(PvtoolError):
    """Bad user input (file, key, column, row): exit code 2."""

    exit_code = 2


class WriteError(PvtoolError):
    """An output that cannot be written, e.g. a full disk: exit code 1."""

    exit_code = 1


class NumericalError(PvtoolError):
    """A numerical failure such as a diverging simulation: exit code 1."""

    exit_code = 1


def check_format(src: str, key: str, value: Any, current: int) -> int:
    """The layout version ``value`` of a pvtool file (rig, gains, summary) under ``key``:
    a positive integer not newer than ``current``, the version this pvtool reads."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(f"{src}: {key} must be a positive integer, got {value!r}")
    if value > current:
        raise InputError(f"{src}: {key} = {value} was written by a newer pvtool; this one "
                         f"reads format {current} (upgrade pvtool)")
    return value

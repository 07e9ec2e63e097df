"""Error types that the command line maps to exit codes.

``InputError`` (exit code 2) is for anything the user gave that is wrong: a file, a key,
a column, a row. ``NumericalError`` (exit code 1) is for a simulation or fit that fails
numerically, e.g. a diverging closed loop.
"""


class PvtoolError(Exception):
    """Base class of pvtool's user-facing errors; ``str(err)`` is one line."""

    exit_code = 1


class InputError(PvtoolError):
    """Bad user input (file, key, column, row): exit code 2."""

    exit_code = 2


class NumericalError(PvtoolError):
    """A numerical failure such as a diverging simulation: exit code 1."""

    exit_code = 1

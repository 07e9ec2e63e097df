"""Where a rig log comes from, for the one-line messages of every reader."""

from __future__ import annotations

import os
import shlex
import stat
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pvtool.errors import InputError


class Source:
    """A log file for the messages: its label, where its header is, how its data rows
    are described (``data row 3``; a reader may add where they are in the file), and
    the pvtool signal of each channel a channel map renamed (``signals``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.label = str(path)
        self.header = "header"
        self.signals: dict[str, str] = {}

    def column(self, name: str) -> str:
        """``column 'name'``, with the pvtool signal of a mapped channel:
        ``column 'Boom_P_head' (P1)``."""
        signal = self.signals.get(name)
        return f"column {name!r}" + (f" ({signal})" if signal and signal != name else "")

    def error(self, column: str | list[str] | None, where: str | None, problem: str) -> InputError:
        """Build the one-line error ``file: column 'c', where: problem``."""
        parts = [self.label]
        if isinstance(column, list) and len(column) == 1:
            column = column[0]
        if isinstance(column, list):
            column = ", ".join(repr(c) for c in column)
            parts.append(f"columns {column}" + (f", {where}" if where else ""))
        elif column is not None:
            parts.append(self.column(column) + (f", {where}" if where else ""))
        elif where:
            parts.append(where)
        return InputError(one_line(": ".join([*parts, problem])))

    def rows(self, first: int, last: int | None = None) -> str:
        """Describe data row positions ``first``..``last`` (0-based) for a message."""
        if last is None or last == first:
            return f"data row {first + 1}"
        return f"data rows {first + 1}-{last + 1}"

    def runs(self, positions: NDArray[np.intp], limit: int = 3) -> str:
        """Describe sorted row positions as runs, e.g. 'data rows 3-5 (lines 7-9), ...'."""
        breaks = np.flatnonzero(np.diff(positions) != 1)
        starts = np.concatenate(([0], breaks + 1))
        ends = np.concatenate((breaks, [positions.size - 1]))
        parts = [
            self.rows(int(positions[s]), int(positions[e]))
            for s, e in zip(starts, ends, strict=True)
        ]
        more = len(parts) - limit
        return ", ".join(parts[:limit]) + (f" and {more} more runs" if more > 0 else "")


def read_bytes(src: Source, size: int = -1) -> bytes:
    """The first ``size`` bytes (all: -1) of the file ``src.path``; InputError when it is
    missing, a directory, not a regular file (a FIFO would block) or unreadable."""
    try:
        mode = os.stat(src.path).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError
        if not stat.S_ISREG(mode):
            raise src.error(None, None, "not a regular file (a FIFO, device or socket); "
                            "give a rig log file")
        with open(src.path, "rb") as fh:
            return fh.read(size)
    except FileNotFoundError:
        raise src.error(None, None, "file not found") from None
    except IsADirectoryError:
        raise src.error(None, None, "is a directory, not a rig log file") from None
    except OSError as err:
        raise src.error(None, None, f"cannot read file: {err.strerror or err}") from None


def map_fix(src: Source) -> str:
    """The fix of a file whose channels are not pvtool's signals: a channel map, and the
    command that writes one to fill in."""
    return (f"map the file's channels to pvtool's signals with --columns map.toml "
            f"(pvtool columns {shlex.quote(src.label)} > map.toml writes one to fill in)")


def plural(n: int, noun: str, numbered: bool = True) -> str:
    """``"1 row"``, ``"2 rows"`` (``numbered=False``: the noun only, plural unless 1)."""
    word = noun if n == 1 else noun + "s"
    return f"{n} {word}" if numbered else word


def one_line(message: str) -> str:
    """``message`` with its line breaks escaped."""
    return message.replace("\r", "\\r").replace("\n", "\\n")

"""Readers of rig logs: one module per file format, each producing the checked
:class:`~pvtool.identify.readers.riglog.RigLog` (``RIG_LOG_FORMAT.md``).

* :mod:`~pvtool.identify.readers.riglog`: the checked log, its contract checks
  (:func:`~pvtool.identify.readers.riglog.checked_log`) and the one-line messages;
* :mod:`~pvtool.identify.readers.csvlog`: CSV text (``.csv``, ``.csv.gz``).

A new format gets its own module here: it parses the file into a
:class:`~pvtool.identify.readers.riglog.Table` (column names in the contract's terms,
through a module-level map from the format's own names) and returns
:func:`~pvtool.identify.readers.riglog.checked_log`; :func:`read_log` chooses the reader.
"""

from __future__ import annotations

import os

from pvtool.identify.readers.csvlog import read_csv_log
from pvtool.identify.readers.riglog import COLUMNS, RigLog

__all__ = ["COLUMNS", "RigLog", "read_log"]


def read_log(
    path: str | os.PathLike[str],
    *,
    drop_bad_rows: bool = False,
    v_range: tuple[float, float] = (0.0, 10.0),
) -> RigLog:
    """Read and check a rig log (today every file is read as CSV text, gzip or not).

    Parameters
    ----------
    path : path
        The log file.
    drop_bad_rows : bool
        Drop rows with missing or non-numeric values in the known columns (with a notice)
        instead of refusing the file.
    v_range : tuple of float
        Valve command range ``(low, high)``, V, inclusive.

    Returns
    -------
    RigLog
        The data in SI units with metadata and notices.

    Raises
    ------
    InputError
        The file breaks the format; the one-line message names the file, the column and
        the data row(s).
    ValueError
        ``v_range`` is not ``(low, high)`` with ``low < high``.
    """
    return read_csv_log(path, drop_bad_rows=drop_bad_rows, v_range=v_range)

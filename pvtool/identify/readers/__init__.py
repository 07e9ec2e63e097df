"""Readers of rig logs: one module per file format, each producing the checked
:class:`~pvtool.identify.readers.riglog.RigLog` (docs/rig-logs.md).

* :mod:`~pvtool.identify.readers.riglog`: the checked log, its contract checks
  (:func:`~pvtool.identify.readers.riglog.checked_log`) and the one-line messages;
* :mod:`~pvtool.identify.readers.channelmap`: the channel map (``--columns``,
  ``columns.toml``) and :mod:`~pvtool.identify.readers.channels`, which resolves it the
  same way for every format (and :mod:`~pvtool.identify.readers.timebase`, which puts
  channels of different rates on one time base);
* :mod:`~pvtool.identify.readers.csvlog`: text (``.csv``, ``.csv.gz``, TSV, the dialects
  of :mod:`~pvtool.identify.readers.textdialect`);
* :mod:`~pvtool.identify.readers.matlog`: MATLAB ``.mat`` (v5 with scipy, v7.3 with h5py);
* :mod:`~pvtool.identify.readers.tdmslog`: NI TDMS (npTDMS);
* :mod:`~pvtool.identify.readers.mdflog`: ASAM MDF4 (asammdf);
* :mod:`~pvtool.identify.readers.parquetlog`: Parquet (pyarrow);
* :mod:`~pvtool.identify.readers.timecolumn`: time columns of date-times or epoch seconds;
* :mod:`~pvtool.identify.readers.skeleton`: a file's channels unchecked and the channel
  map skeleton of ``pvtool columns``.

A new format gets its own module here: it lists the file's channels as
:class:`~pvtool.identify.readers.channels.FileChannels` (a ``load_...`` function, which
:func:`~pvtool.identify.readers.skeleton.list_channels` calls too), resolves them with
:func:`~pvtool.identify.readers.channels.resolve` and
:func:`~pvtool.identify.readers.channels.select`, and returns
:func:`~pvtool.identify.readers.riglog.checked_log`; :func:`read_log` chooses the reader by
the file's first bytes (then its suffix). The optional libraries are imported through
:func:`~pvtool.identify.readers.extras.require`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from pvtool.identify.readers.channelmap import ChannelMap, find_channel_map
from pvtool.identify.readers.csvlog import read_csv_log
from pvtool.identify.readers.formats import detect_format
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import COLUMNS, RigLog
from pvtool.model.params import VACUUM_TOLERANCE_DEFAULT

__all__ = ["COLUMNS", "ReadOptions", "RigLog", "read_log"]


def read_log(
    path: str | os.PathLike[str],
    *,
    drop_bad_rows: bool = False,
    v_range: tuple[float, float] = (0.0, 10.0),
    vacuum_tolerance: float = VACUUM_TOLERANCE_DEFAULT,
    options: ReadOptions | None = None,
) -> RigLog:
    """Read and check a rig log of any supported format.

    Parameters
    ----------
    path : path
        The log file.
    drop_bad_rows : bool
        Drop rows with missing or non-numeric values in the known columns (with a notice)
        instead of refusing the file.
    v_range : tuple of float
        Valve command range ``(low, high)``, V, inclusive.
    vacuum_tolerance : float
        Pressure readings down to -1 bar gauge minus this, Pa, are readings at vacuum.
    options : ReadOptions, optional
        All reading options (channel map, text dialect); when given, the three
        parameters above are ignored.

    Returns
    -------
    RigLog
        The data in SI units with metadata and notices.

    Raises
    ------
    InputError
        The file breaks the format; the one-line message names the file, the column (and
        the map's signal) and the data row(s). A format whose optional library is not
        installed names the ``pip install`` command.
    ValueError
        ``v_range`` is not ``(low, high)`` with ``low < high``.
    """
    if options is None:
        options = ReadOptions(drop_bad_rows=drop_bad_rows, v_range=v_range,
                              vacuum_tolerance=vacuum_tolerance)
    path = Path(path)
    chmap = find_channel_map(path, options.columns)
    return _reader(detect_format(path))(path, options, chmap)


def _reader(fmt: str) -> Callable[[Path, ReadOptions, ChannelMap | None], RigLog]:
    """The reader function of a format name of :func:`detect_format` (imported lazily:
    the binary readers pull in their libraries)."""
    if fmt == "text":
        return read_csv_log
    if fmt == "mat":
        from pvtool.identify.readers.matlog import read_mat_log
        return read_mat_log
    if fmt == "tdms":
        from pvtool.identify.readers.tdmslog import read_tdms_log
        return read_tdms_log
    if fmt == "mdf":
        from pvtool.identify.readers.mdflog import read_mdf_log
        return read_mdf_log
    from pvtool.identify.readers.parquetlog import read_parquet_log
    return read_parquet_log

"""Reader of rig logs in Parquet (pyarrow, ``pip install 'pvtool[parquet]'``), for logs
already converted from a DAQ's format.

Each column is a channel; a field's metadata key ``unit`` is the channel's unit, the
schema's key-value metadata (other than pandas' and arrow's own) is the log's metadata
(``payload_kg`` among it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvtool.identify.readers.binsource import BinarySource, check_readable, library_error
from pvtool.identify.readers.channelmap import ChannelMap
from pvtool.identify.readers.channels import FileChannels, checked_channels
from pvtool.identify.readers.extras import require
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import RigLog

_OWN_KEYS = (b"pandas", b"ARROW:schema")


def read_parquet_log(path: Path, options: ReadOptions, chmap: ChannelMap | None) -> RigLog:
    """Read and check a Parquet rig log (see :func:`pvtool.identify.readers.read_log`)."""
    src, found, values, metadata = load_parquet(path)
    return checked_channels(src, found, values, chmap, options, metadata)


def load_parquet(path: Path
                 ) -> tuple[BinarySource, FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """The columns of a Parquet file, their values and the schema's metadata."""
    src = BinarySource(path, "Parquet")
    check_readable(src)
    pq = require("pyarrow.parquet", path, "Parquet")
    try:
        table = pq.read_table(path)
    except Exception as err:  # pyarrow raises ArrowInvalid, OSError, ...
        raise library_error(src, err) from None
    if table.num_columns == 0 or table.num_rows == 0:
        raise src.error(None, None, "no columns or no rows")
    units = {}
    for f in table.schema:
        meta = f.metadata or {}
        if b"unit" in meta:
            units[f.name] = meta[b"unit"].decode("utf-8", "replace").strip() or None
    metadata = {k.decode("utf-8", "replace"): v.decode("utf-8", "replace")
                for k, v in (table.schema.metadata or {}).items() if k not in _OWN_KEYS}
    names = [str(n) for n in table.column_names]
    values = {n: table.column(i).to_numpy(zero_copy_only=False) for i, n in enumerate(names)}
    found = FileChannels(names=names, units=units, unit_where="the field metadata")
    return src, found, values, metadata

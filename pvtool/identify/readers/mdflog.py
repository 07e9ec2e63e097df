"""Reader of rig logs in ASAM MDF4 (asammdf, ``pip install 'pvtool[mdf]'``), as vehicle
and test-bench loggers write them.

Every channel (master channels aside) is a channel, named as in the file (``name
(group N)`` when two groups have one of the same name), with its unit and its own time
stamps; channels at different rates are resampled onto the fastest
(:mod:`~pvtool.identify.readers.timebase`).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from pvtool.identify.readers.binsource import (
    BinarySource,
    check_readable,
    library_error,
    quiet_library,
)
from pvtool.identify.readers.channelmap import ChannelMap
from pvtool.identify.readers.channels import FileChannels, checked_channels
from pvtool.identify.readers.extras import require
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import RigLog


def read_mdf_log(path: Path, options: ReadOptions, chmap: ChannelMap | None) -> RigLog:
    """Read and check an MDF4 rig log (see :func:`pvtool.identify.readers.read_log`)."""
    src, found, values, metadata = load_mdf(path)
    return checked_channels(src, found, values, chmap, options, metadata)


def load_mdf(path: Path
             ) -> tuple[BinarySource, FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """The channels of an MDF4 file and their values (no metadata)."""
    src = BinarySource(path, "MDF4")
    check_readable(src)
    asammdf = require("asammdf", path, "MDF4")
    failure = None
    with quiet_library("asammdf"):
        try:
            signals = _signals(asammdf, path)
        except Exception as err:  # asammdf raises MdfException, struct.error, ...
            failure = library_error(src, err)
    if failure is not None:
        raise failure
    if not signals:
        raise src.error(None, None, "no channels")
    count = Counter(s.name for _, s in signals)
    found = FileChannels(names=[], unit_where="the channel units")
    values = {}
    for g, sig in signals:
        name = sig.name if count[sig.name] == 1 else f"{sig.name} (group {g})"
        found.names.append(name)
        values[name] = np.asarray(sig.samples)
        if sig.unit and sig.unit.strip():
            found.units[name] = sig.unit.strip()
        found.times[name] = np.asarray(sig.timestamps, dtype=np.float64)
    return src, found, values, {}


def _signals(asammdf: ModuleType, path: Path) -> list[tuple[int, Any]]:
    """``(group, Signal)`` of every channel but the masters."""
    with asammdf.MDF(path) as mdf:
        signals = []
        for g, group in enumerate(mdf.groups):
            master = mdf.masters_db.get(g)
            for i, ch in enumerate(group.channels):
                if i != master:
                    signals.append((g, mdf.get(ch.name, group=g, index=i)))
    return signals

"""Reader of rig logs in NI TDMS (npTDMS, ``pip install 'pvtool[tdms]'``), as LabVIEW
writes them.

Every channel of every group is a channel, named as in the file (``group/channel`` when
two groups have a channel of the same name); its ``unit_string`` property is its unit,
its waveform properties (``wf_increment``, ``wf_start_offset``) its time axis; channels
at different rates are resampled onto the fastest (:mod:`~pvtool.identify.readers.timebase`).
The file's root properties are the log's metadata (``payload_kg`` among them).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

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


def read_tdms_log(path: Path, options: ReadOptions, chmap: ChannelMap | None) -> RigLog:
    """Read and check a TDMS rig log (see :func:`pvtool.identify.readers.read_log`)."""
    src, found, values, metadata = load_tdms(path)
    return checked_channels(src, found, values, chmap, options, metadata)


def load_tdms(path: Path
              ) -> tuple[BinarySource, FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """The channels of a TDMS file, their values and the file's root properties."""
    src = BinarySource(path, "TDMS")
    check_readable(src)
    nptdms = require("nptdms", path, "TDMS")
    failure = None
    with quiet_library("nptdms") as warned:
        try:
            tdms = nptdms.TdmsFile.read(path)
            channels = [(g.name, c) for g in tdms.groups() for c in g.channels()]
            data = [np.asarray(c[:]) for _, c in channels]
        except Exception as err:  # npTDMS raises ValueError, EOFError, struct.error, ...
            failure = library_error(src, err)
    if failure is not None:
        raise failure
    short = [w for w in warned if "less data than expected" in w or "not a multiple" in w]
    if short:
        raise src.error(None, None, "truncated TDMS file: its last segment has less data "
                        "than its header says")
    if not channels:
        raise src.error(None, None, "no channels (every group is empty)")
    count = Counter(c.name for _, c in channels)
    found = FileChannels(names=[], unit_where="the channel properties")
    values = {}
    for (group, ch), v in zip(channels, data, strict=True):
        name = ch.name if count[ch.name] == 1 else f"{group}/{ch.name}"
        found.names.append(name)
        values[name] = v
        unit = str(ch.properties.get("unit_string", "")).strip()
        if unit:
            found.units[name] = unit
        if "wf_increment" in ch.properties and v.size:
            found.times[name] = (float(ch.properties.get("wf_start_offset", 0.0))
                                 + float(ch.properties["wf_increment"]) * np.arange(v.size))
    metadata = {str(k): str(v) for k, v in tdms.properties.items()
                if isinstance(v, str | int | float) and not isinstance(v, bool)}
    return src, found, values, metadata

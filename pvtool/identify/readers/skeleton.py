"""The channels of a log file of any format, unchecked, and the skeleton of a channel map
that names them (``pvtool columns LOG > map.toml``; docs/rig-logs.md, "Channel maps").

:func:`list_channels` reads a file as far as its channels and their units (a text log's
header is the line above its first data row, title lines skipped); :func:`skeleton_toml`
writes the channel map to fill in: the file's channels with their units as read, in
comments, and one ``[columns]`` entry per pvtool signal, its channel filled in where a
channel has the signal's name and empty (``channel = ""``) otherwise. Filled in, it is
loaded by :func:`~pvtool.identify.readers.channelmap.load_channel_map` like any map.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pvtool.errors import InputError
from pvtool.identify.readers.channels import FileChannels
from pvtool.identify.readers.formats import detect_format
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import COLUMNS, REQUIRED_COLUMNS
from pvtool.identify.readers.units import UNIT_FACTORS, parse_column_name
from pvtool.tomlfile import toml_string

SIGNALS = {
    "t": "time since the start of the log (or date-times, epoch seconds)",
    "q2": "boom joint angle, positive = boom up",
    "P1": "head-end chamber pressure, gauge",
    "P2": "rod-end chamber pressure, gauge",
    "Ps": "supply pressure at the valve block, gauge",
    "Pt": "tank pressure at the valve block, gauge (optional: 0 Pa without it)",
    "v1": "command of valve 1, head chamber -> tank",
    "v2": "command of valve 2, supply -> head chamber",
    "v3": "command of valve 3, head chamber <-> rod chamber",
    "v4": "command of valve 4, supply -> rod chamber",
    "v5": "command of valve 5, rod chamber -> tank",
}
"""What each pvtool signal is, for the skeleton's comments."""

_SEPARATOR_NAMES = {",": ",", ";": ";", "\t": "tab"}
_FORMATS = {"text": "text", "mat": "MATLAB", "tdms": "TDMS", "mdf": "MDF4",
            "parquet": "Parquet"}


@dataclass(frozen=True)
class Listing:
    """A log file's channels: the file, its format (:func:`detect_format`), the channels
    (with the units the file gives), text logs' dialect as detected (``separator``,
    ``decimal``, ``encoding``) and the reader's notices."""

    path: Path
    format: str
    found: FileChannels
    dialect: dict[str, str] = field(default_factory=dict)
    notices: tuple[str, ...] = ()

    def unit(self, name: str) -> str | None:
        """The unit the file gives channel ``name`` (its units entry, else ``[unit]`` in
        its name), None when it gives none."""
        unit = self.found.units.get(name)
        if unit is None:
            try:
                unit = parse_column_name(name)[1]
            except InputError:
                unit = None
        return unit


def list_channels(path: str | Path, options: ReadOptions | None = None) -> Listing:
    """The channels of the log file ``path`` (of any format read), unchecked; InputError
    when the file cannot be read as far as its channels."""
    path = Path(path)
    options = options or ReadOptions()
    fmt = detect_format(path)
    if fmt == "text":
        from pvtool.identify.readers.csvlog import text_header

        head = text_header(path, options, None, find_header=True)
        dialect = {"separator": _SEPARATOR_NAMES[head.sep], "decimal": head.decimal,
                   "encoding": head.encoding}
        return Listing(path, fmt, head.found, dialect, tuple(head.notices))
    if fmt == "mat":
        from pvtool.identify.readers.matlog import load_mat as load
    elif fmt == "tdms":
        from pvtool.identify.readers.tdmslog import load_tdms as load
    elif fmt == "mdf":
        from pvtool.identify.readers.mdflog import load_mdf as load
    else:
        from pvtool.identify.readers.parquetlog import load_parquet as load
    _, found, _, _ = load(path)
    return Listing(path, fmt, found, notices=tuple(found.notices))


def skeleton_toml(listing: Listing) -> str:
    """The channel map skeleton of ``listing`` (see the module docstring)."""
    found, name = listing.found, listing.path.name
    units = "; ".join(f"{q} {', '.join(f)}" for q, f in UNIT_FACTORS.items())
    lines = [
        f"# Channel map of {name} ({_FORMATS[listing.format]}), written by pvtool columns.",
        '# Give each pvtool signal the channel of the file that holds it (channel = "NAME"),',
        f"# then: pvtool identify {name} --columns map.toml ...",
        '# A channel without unit = "..." takes the unit the file gives (listed below), else',
        "# pvtool's default (Pa, rad, s, V); scale and offset calibrate it; value = NUMBER",
        '# (SI) makes a signal a constant. The layout: docs/rig-logs.md, "Channel maps".',
        f"# Units: {units}.",
        "#",
        f"# The file's channels ({len(found.names)}), with the unit the file gives:",
    ]
    width = max((len(toml_string(n)) for n in found.names), default=0)
    lines += [f"#   {toml_string(n):<{width}}  {listing.unit(n) or '(none)'}"
              for n in found.names]
    entries = [_entry(listing, signal) for signal in COLUMNS]
    width = max(len(e) for e, _ in entries)
    lines += ["", "[columns]"] + [f"{e:<{width}}  # {note}" for e, note in entries]
    if listing.dialect:
        lines += ["", "# As detected; uncomment to set them:", "# [format]"]
        lines += [f"# {key} = {toml_string(value)}" for key, value in listing.dialect.items()]
    return "\n".join(lines) + "\n"


def _entry(listing: Listing, signal: str) -> tuple[str, str]:
    """The ``[columns]`` entry of ``signal`` and its comment: its channel where the file
    has one of its name, else empty; commented out when the signal may be left out
    (``Pt``, and ``t`` when the channels have their own time axes)."""
    found = listing.found
    channel = next((n for n in found.names if _base(n) == signal), None)
    note = SIGNALS[signal]
    optional = signal not in REQUIRED_COLUMNS
    if signal == "t" and channel is None and found.times:
        optional, note = True, "leave out: the time of the channels' own time axes"
    entry = f"{signal:<2} = {{ channel = {toml_string(channel or '')} }}"
    return ("# " if optional and channel is None else "") + entry, note


def _base(name: str) -> str:
    try:
        return parse_column_name(name)[0]
    except InputError:
        return name

"""How to read a log: the options every reader takes (``pvtool identify``'s reading
options and the rig's sensor tolerance)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pvtool.model.params import VACUUM_TOLERANCE_DEFAULT


@dataclass(frozen=True)
class ReadOptions:
    """Reading options of :func:`pvtool.identify.readers.read_log`.

    Attributes
    ----------
    drop_bad_rows : drop rows with missing or non-numeric values (with a notice) instead
        of refusing the file
    v_range : valve command range ``(low, high)``, V, inclusive
    vacuum_tolerance : pressure readings down to -1 bar gauge minus this (Pa) are readings
        at vacuum; below is an error
    columns : channel map file (None: ``columns.toml`` beside the log, if there is one)
    separator, decimal : text logs: field separator (``,`` ``;`` tab) and decimal mark
        (``.`` ``,``); None: the map's ``[format]``, else detected
    """

    drop_bad_rows: bool = False
    v_range: tuple[float, float] = (0.0, 10.0)
    vacuum_tolerance: float = VACUUM_TOLERANCE_DEFAULT
    columns: Path | None = None
    separator: str | None = None
    decimal: str | None = None

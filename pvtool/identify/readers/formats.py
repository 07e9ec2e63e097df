"""Which reader a log file needs: by its first bytes (the formats' signatures), then by
its suffix (so that a truncated binary file gets its format's message), else text."""

from __future__ import annotations

import os
import stat
from pathlib import Path

_SIGNATURES: tuple[tuple[bytes, str], ...] = (
    (b"MATLAB", "mat"),             # v5 and v7.3 MAT-files start with a text header
    (b"\x89HDF\r\n\x1a\n", "mat"),  # HDF5 without the MATLAB header
    (b"TDSm", "tdms"),              # TDMS lead-in tag
    (b"MDF     ", "mdf"),           # MDF identification block
    (b"PAR1", "parquet"),
)

_SUFFIXES = {".mat": "mat", ".tdms": "tdms", ".mf4": "mdf", ".mdf": "mdf", ".dat": "mdf",
             ".parquet": "parquet", ".pq": "parquet"}


def detect_format(path: Path) -> str:
    """``"text"``, ``"mat"``, ``"tdms"``, ``"mdf"`` or ``"parquet"`` for the file ``path``
    (an unreadable file is ``"text"``: that reader words the error)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return "text"  # never open a FIFO here: it would block
        with open(path, "rb") as fh:
            head = fh.read(16)
    except OSError:
        return "text"
    for magic, fmt in _SIGNATURES:
        if head.startswith(magic):
            return fmt
    return _SUFFIXES.get(path.suffix.lower(), "text")

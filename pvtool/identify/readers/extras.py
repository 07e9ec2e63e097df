"""Optional libraries of the binary log readers, installed with pvtool's extras
(``pip install 'pvtool[tdms]'``); a missing one is a one-line error with the command."""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from pvtool.errors import InputError

EXTRAS = {"nptdms": "tdms", "asammdf": "mdf", "pyarrow.parquet": "parquet", "h5py": "mat73"}
"""The extra that installs each optional module."""


def require(module: str, path: Path, what: str) -> ModuleType:
    """Import ``module`` (one of :data:`EXTRAS`) to read ``path`` (a ``what`` file);
    InputError naming the install command when it is missing."""
    try:
        return importlib.import_module(module)
    except ImportError:
        extra = EXTRAS[module]
        raise InputError(f"{path}: reading {what} files needs the optional package "
                         f"{module.split('.')[0]}: pip install 'pvtool[{extra}]'") from None

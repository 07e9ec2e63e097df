"""Reader of rig logs in MATLAB ``.mat`` files: v5 with ``scipy.io`` (a core dependency),
v7.3 (HDF5) with h5py (``pip install 'pvtool[mat73]'``).

Two layouts (docs/rig-logs.md, "Formats"):

* one vector per channel, the variable named as the channel (v5 and v7.3);
* the ControlDesk layout (v5): a struct with ``X`` = time (a struct with ``Data`` and
  ``Name``) and ``Y`` = the channels (a struct array with ``Name``, ``Data`` and
  optionally ``Unit``); every channel then has ``X`` as its time axis, and ``X``'s name is
  a channel too.

Scalars, strings and matrices are not channels; text variables of the vector layout
(e.g. ``payload_kg``) are ignored.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pvtool.identify.readers.binsource import (
    BinarySource,
    check_readable,
    library_error,
    vector,
)
from pvtool.identify.readers.channelmap import ChannelMap
from pvtool.identify.readers.channels import FileChannels, checked_channels
from pvtool.identify.readers.extras import require
from pvtool.identify.readers.options import ReadOptions
from pvtool.identify.readers.riglog import RigLog


def read_mat_log(path: Path, options: ReadOptions, chmap: ChannelMap | None) -> RigLog:
    """Read and check a MATLAB rig log (see :func:`pvtool.identify.readers.read_log`)."""
    src = BinarySource(path, "MATLAB")
    check_readable(src)
    with open(path, "rb") as fh:
        head = fh.read(128)
    if head.startswith(b"MATLAB 7.3") or head.startswith(b"\x89HDF"):
        found, values, metadata = _read_v73(src)
    else:
        found, values, metadata = _read_v5(src)
    if not found.names:
        raise src.error(None, None, "no channels: no numeric vector variables and no "
                        "ControlDesk struct (X, Y with Name and Data)")
    return checked_channels(src, found, values, chmap, options, metadata)


def _read_v5(src: BinarySource) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    from scipy.io import loadmat
    from scipy.io.matlab import mat_struct

    try:
        doc = loadmat(src.path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:  # v7.3 without the usual header
        return _read_v73(src)
    except Exception as err:  # scipy raises ValueError, TypeError, OSError, ...
        raise library_error(src, err) from None
    variables = {k: v for k, v in doc.items() if not k.startswith("__")}
    for name, value in variables.items():
        if isinstance(value, mat_struct) and {"X", "Y"} <= set(value._fieldnames):
            return _controldesk(src, name, value)
    return _vectors(variables)


def _vectors(variables: dict[str, Any]
             ) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    values: dict[str, np.ndarray] = {}
    metadata: dict[str, str] = {}
    for name, value in variables.items():
        arr = vector(value)
        if arr is not None and arr.dtype.kind in "fiub":
            values[name] = arr
        elif np.ndim(value) == 0 and np.asarray(value).dtype.kind in "fiuUS":
            metadata[name] = str(np.asarray(value).item())
    return FileChannels(names=list(values)), values, metadata


def _controldesk(src: BinarySource, var: str, struct: Any
                 ) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """The channels of a ControlDesk struct ``var``."""
    xs = np.atleast_1d(struct.X)
    t = vector(getattr(xs[0], "Data", None))
    if t is None or t.dtype.kind not in "fiu":
        raise src.error(var, None, "ControlDesk struct: X.Data is not a time vector")
    t = t.astype(np.float64)
    x_name = _text(getattr(xs[0], "Name", None)) or "time"
    found = FileChannels(names=[x_name], unit_where="the struct's Unit fields",
                         time_name=x_name)
    found.times[x_name] = t
    values = {x_name: t}
    for k, ch in enumerate(np.atleast_1d(struct.Y), start=1):
        name = _text(getattr(ch, "Name", None))
        data = vector(getattr(ch, "Data", None))
        if not name or data is None:
            raise src.error(var, None, f"ControlDesk struct: Y({k}) needs a Name and a "
                            "Data vector")
        found.names.append(name)
        values[name] = data
        found.times[name] = t
        unit = _text(getattr(ch, "Unit", None))
        if unit:
            found.units[name] = unit
    return found, values, {}


def _text(value: Any) -> str:
    """A MATLAB char field as text (an empty char array is ``""``)."""
    if value is None or (isinstance(value, np.ndarray) and value.size == 0):
        return ""
    return str(value).strip()


def _read_v73(src: BinarySource
              ) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """A v7.3 (HDF5) file: its top-level numeric vectors (MATLAB writes them transposed,
    1xN or Nx1: either reads)."""
    h5py = require("h5py", src.path, "MATLAB v7.3")
    variables: dict[str, Any] = {}
    try:
        with h5py.File(src.path, "r") as f:
            for name, item in f.items():
                if isinstance(item, h5py.Dataset) and not name.startswith("#"):
                    variables[name] = item[()]
    except Exception as err:  # h5py raises OSError, KeyError, ...
        raise library_error(src, err) from None
    return _vectors(variables)

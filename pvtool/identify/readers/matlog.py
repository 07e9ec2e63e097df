"""Reader of rig logs in MATLAB ``.mat`` files: v5 with ``scipy.io`` (a core dependency),
v7.3 (HDF5) with h5py (``pip install 'pvtool[mat73]'``).

Two layouts (docs/rig-logs.md, "Formats"):

* one vector per channel, the variable named as the channel (v5 and v7.3);
* the ControlDesk layout (v5): a struct with ``X`` = time (a struct with ``Data`` and
  ``Name``) and ``Y`` = the channels (a struct array with ``Name``, ``Data`` and
  optionally ``Unit``); every channel then has ``X`` as its time axis, and ``X``'s name is
  a channel too.

In the vector layout, variables that are not numeric series are not channels: text
(MATLAB ``char``, which v7.3 stores as uint16 with ``MATLAB_class = 'char'``) and
scalars are read as metadata (``payload_kg``, an operator's name), cells, structs,
matrices and vectors of another length than the series are skipped; one notice names
them all. A vector of another length that is a pvtool signal or a channel of the map
stays a channel, and its length is the error.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from pvtool.errors import InputError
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
from pvtool.identify.readers.units import COLUMN_QUANTITIES, parse_column_name

#: MATLAB classes of v7.3 variables that hold no numbers of a series.
_NOT_NUMBERS = ("cell", "struct", "function_handle", "opaque", "object", "string")


def read_mat_log(path: Path, options: ReadOptions, chmap: ChannelMap | None) -> RigLog:
    """Read and check a MATLAB rig log (see :func:`pvtool.identify.readers.read_log`)."""
    src, found, values, metadata = load_mat(path, chmap)
    return checked_channels(src, found, values, chmap, options, metadata)


def load_mat(path: Path, chmap: ChannelMap | None = None
             ) -> tuple[BinarySource, FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """The channels of a MATLAB file, their values and the file's metadata (``chmap``:
    its channels stay channels whatever their length)."""
    src = BinarySource(path, "MATLAB")
    check_readable(src)
    with open(path, "rb") as fh:
        head = fh.read(128)
    wanted = set() if chmap is None else {e.channel for e in chmap.entries.values()}
    if head.startswith(b"MATLAB 7.3") or head.startswith(b"\x89HDF"):
        found, values, metadata = _read_v73(src, wanted)
    else:
        found, values, metadata = _read_v5(src, wanted)
    if not found.names:
        raise src.error(None, None, "no channels: no numeric vector variables and no "
                        "ControlDesk struct (X, Y with Name and Data)")
    return src, found, values, metadata


def _read_v5(src: BinarySource, wanted: set[str | None]
             ) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    from scipy.io import loadmat
    from scipy.io.matlab import mat_struct

    try:
        doc = loadmat(src.path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:  # v7.3 without the usual header
        return _read_v73(src, wanted)
    except Exception as err:  # scipy raises ValueError, TypeError, OSError, ...
        raise library_error(src, err) from None
    variables = {k: v for k, v in doc.items() if not k.startswith("__")}
    for name, value in variables.items():
        if isinstance(value, mat_struct) and {"X", "Y"} <= set(value._fieldnames):
            return _controldesk(src, name, value)
    classes = {k: "struct" for k, v in variables.items() if isinstance(v, mat_struct)}
    return _vectors(variables, classes, wanted)


def _vectors(variables: dict[str, Any], classes: dict[str, str], wanted: set[str | None],
             skipped: list[str] | None = None
             ) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """The numeric series among ``variables`` (``classes``: their MATLAB classes where
    known), the metadata (text, scalars) and a notice of the variables that are not
    channels (``skipped``: those already left out)."""
    values: dict[str, np.ndarray] = {}
    metadata: dict[str, str] = {}
    skipped = list(skipped or [])
    for name, value in variables.items():
        cls = classes.get(name, "")
        arr = np.asarray(value) if cls not in _NOT_NUMBERS else None
        if cls == "char":  # v7.3: UTF-16 code units, the matrix transposed
            metadata[name] = " ".join("".join(map(chr, row)).rstrip()
                                      for row in np.atleast_2d(arr).T)
        elif arr is None or arr.dtype.kind not in "fiubUS":
            skipped.append(f"{name!r} ({cls or 'cell'})")
        elif arr.size == 1:
            metadata[name] = str(arr.reshape(-1)[0])
        elif arr.size == 0:
            skipped.append(f"{name!r} (empty)")
        elif vector(arr) is None or arr.dtype.kind in "US":
            shape = "x".join(map(str, arr.shape))
            kind = "text" if arr.dtype.kind in "US" else f"{shape} matrix"
            skipped.append(f"{name!r} ({kind})")
        else:
            values[name] = vector(arr)
    lengths = Counter(v.size for v in values.values())
    n = max(lengths, key=lambda k: (lengths[k], k)) if lengths else 0
    for name in [k for k, v in values.items() if v.size != n and not _is_wanted(k, wanted)]:
        skipped.append(f"{name!r} ({values.pop(name).size} samples; the series have {n})")
    found = FileChannels(names=list(values))
    if metadata or skipped:
        read = ", ".join(repr(k) for k in metadata)
        found.notices.append("variables that are not channels: "
                             + (f"{read} read as metadata" if read else "")
                             + ("; " if read and skipped else "")
                             + (", ".join(skipped) + " skipped" if skipped else ""))
    return found, values, metadata


def _is_wanted(name: str, wanted: set[str | None]) -> bool:
    """Whether ``name`` is a channel of the map or names a pvtool signal."""
    try:
        base = parse_column_name(name)[0]
    except InputError:
        base = name
    return name in wanted or base in COLUMN_QUANTITIES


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


def _read_v73(src: BinarySource, wanted: set[str | None]
              ) -> tuple[FileChannels, dict[str, np.ndarray], dict[str, str]]:
    """A v7.3 (HDF5) file: its top-level variables, with their ``MATLAB_class`` (MATLAB
    writes vectors transposed, 1xN or Nx1: either reads; structs are groups, cells
    references, empty arrays marked ``MATLAB_empty``, objects ``MATLAB_object_decode``)."""
    h5py = require("h5py", src.path, "MATLAB v7.3")
    variables: dict[str, Any] = {}
    classes: dict[str, str] = {}
    skipped: list[str] = []
    try:
        with h5py.File(src.path, "r") as f:
            for name, item in f.items():
                if name.startswith("#"):  # MATLAB's #refs# and #subsystem#
                    continue
                cls = item.attrs.get("MATLAB_class", b"")
                cls = cls.decode("ascii", "replace") if isinstance(cls, bytes) else str(cls)
                if not isinstance(item, h5py.Dataset):  # a struct (or a sparse matrix)
                    skipped.append(f"{name!r} ({cls if cls == 'struct' else 'group'})")
                    continue
                if item.attrs.get("MATLAB_empty", 0):
                    skipped.append(f"{name!r} (empty)")
                    continue
                if "MATLAB_object_decode" in item.attrs:  # string, datetime, table, ...
                    skipped.append(f"{name!r} ({cls or 'object'})")
                    continue
                variables[name] = item[()]
                classes[name] = "cell" if item.dtype.kind == "O" else cls
    except Exception as err:  # h5py raises OSError, KeyError, ...
        raise library_error(src, err) from None
    return _vectors(variables, classes, wanted, skipped)

"""Reading pvtool's JSON documents (``summary.json``, ``metrics.json``) with checks.

Every problem is an ``InputError`` with one line naming the file and the dotted key, e.g.
``summary.json: key 'valves.v3.K[4]' must be a finite number, got 'x'``.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

from pvtool.errors import InputError
from pvtool.fileio import TABLE_LIMIT, read_input


def finite_or_none(x: float | None) -> float | None:
    """``float(x)``, or None for None and non-finite numbers (JSON has no NaN)."""
    return float(x) if x is not None and math.isfinite(x) else None


def read_json(path: Path) -> tuple[Any, str]:
    """The parsed document of ``path`` (a regular file of at most
    :data:`~pvtool.fileio.TABLE_LIMIT` bytes) and the sha256 of its bytes."""
    raw = read_input(path, "JSON", TABLE_LIMIT)
    try:
        return json.loads(raw.decode("utf-8")), hashlib.sha256(raw).hexdigest()
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: not valid JSON: {err}") from err
    except RecursionError:  # arrays or objects nested thousands deep
        raise InputError(f"{path}: not a pvtool JSON document (nested too deeply to "
                         "read)") from None


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", dict: "an object", list: "a list", bool: "true or false",
             int: "an integer"}
    if isinstance(kind, tuple):
        return " or ".join(names.get(k, k.__name__) for k in kind)
    return names.get(kind, kind.__name__)


def key(path: Path | str, d: Any, name: str, kind: type | tuple[type, ...], where: str = "",
        optional: bool = False) -> Any:
    """``d[name]`` checked to be a ``kind`` (``float``: any finite number, as float).

    ``where`` is the dotted position of ``d`` in the document; with ``optional`` a missing
    key gives None.
    """
    dotted = f"{where}.{name}" if where else name
    if not isinstance(d, dict):
        raise InputError(f"{path}: {where or 'top level'} must be an object")
    if name not in d:
        if optional:
            return None
        raise InputError(f"{path}: missing key {dotted!r}")
    v = d[name]
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{path}: key {dotted!r} must be a finite number, got {v!r}")
        return float(v)
    if isinstance(v, bool) and kind is not bool:
        raise InputError(f"{path}: key {dotted!r} must be {_kind_name(kind)}, got {v!r}")
    if not isinstance(v, kind):
        raise InputError(f"{path}: key {dotted!r} must be {_kind_name(kind)}, got "
                         f"{type(v).__name__}")
    return v


def num_or_none(path: Path | str, d: Any, name: str, where: str) -> float | None:
    """A finite number or null (``None``); a missing key counts as null."""
    v = d.get(name) if isinstance(d, dict) else None
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{path}: key {where}.{name!r} must be a number or null, got {v!r}")
    return float(v)


def num_list(path: Path | str, d: Any, name: str, where: str, *, nullable: bool = False,
             length: int | None = None, optional: bool = False
             ) -> tuple[float | None, ...] | None:
    """A list of finite numbers (``null`` entries kept as None when ``nullable``)."""
    v = key(path, d, name, list, where, optional=optional)
    if v is None:
        return None
    out: list[float | None] = []
    for i, x in enumerate(v):
        if x is None and nullable:
            out.append(None)
        elif isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise InputError(f"{path}: key '{where}.{name}[{i}]' must be a finite number, "
                             f"got {x!r}")
        else:
            out.append(float(x))
    if length is not None and len(out) != length:
        raise InputError(f"{path}: key '{where}.{name}' has {len(out)} entries, expected "
                         f"{length}")
    return tuple(out)

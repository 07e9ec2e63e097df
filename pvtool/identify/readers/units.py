"""Units of rig log columns and their conversion to SI.

A rig log column name may carry its unit in square brackets, e.g. ``P1[bar]`` or
``q2 [deg]`` (docs/rig-logs.md, "Units"). Accepted units and their SI factors:

- pressure (SI: Pa): ``Pa``, ``kPa``, ``MPa``, ``bar`` (1e5 Pa), ``psi`` (6894.757293168 Pa)
- angle (SI: rad): ``rad``, ``deg``
- time (SI: s): ``s``, ``ms``
- voltage (SI: V): ``V``, ``mV``

Unit names are case-sensitive (``mPa`` is not ``MPa``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pvtool.errors import InputError

SI_UNITS: Mapping[str, str] = MappingProxyType(
    {"pressure": "Pa", "angle": "rad", "time": "s", "voltage": "V"}
)
"""SI unit of each quantity."""

UNIT_FACTORS: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {
        "pressure": MappingProxyType(
            {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "psi": 6894.757293168}
        ),
        "angle": MappingProxyType({"rad": 1.0, "deg": math.pi / 180.0}),
        "time": MappingProxyType({"s": 1.0, "ms": 1e-3}),
        "voltage": MappingProxyType({"V": 1.0, "mV": 1e-3}),
    }
)
"""Accepted units per quantity, each with its factor to the SI unit (value_SI = factor * value)."""

COLUMN_QUANTITIES: Mapping[str, str] = MappingProxyType(
    {
        "t": "time",
        "q2": "angle",
        "P1": "pressure",
        "P2": "pressure",
        "Ps": "pressure",
        "Pt": "pressure",
        **{f"v{i}": "voltage" for i in range(1, 6)},
    }
)
"""Physical quantity of each known rig log column (by base name, without unit)."""

_NAME_RE = re.compile(r"^\s*(?P<base>[^\[\]]*?)\s*(?:\[\s*(?P<unit>[^\[\]]*?)\s*\])?\s*$")


def parse_column_name(name: str) -> tuple[str, str | None]:
    """Split a column name into its base name and its bracketed unit.

    Parameters
    ----------
    name : str
        Column name as written in the header, e.g. ``"P1[bar]"``, ``" P1 [ bar ] "``, ``"t"``.

    Returns
    -------
    tuple of (str, str or None)
        Base name and unit, whitespace stripped, e.g. ``("P1", "bar")``; the unit is None
        when the name has no brackets.

    Raises
    ------
    InputError
        The name has no base, unbalanced or repeated brackets, text after the closing
        bracket, or empty brackets.
    """
    match = _NAME_RE.match(name)
    if match is None:
        raise InputError(
            f"column {name!r}: malformed column name; write the unit in one pair of "
            "square brackets at the end, e.g. 'P1[bar]'"
        )
    base, unit = match.group("base"), match.group("unit")
    if not base:
        raise InputError(f"column {name!r}: column name is empty")
    if unit is not None and not unit:
        raise InputError(f"column {name!r}: empty unit brackets; omit them or name a unit")
    return base, unit


def unit_factor(quantity: str, unit: str | None, *, column: str | None = None) -> float:
    """Return the factor that converts ``unit`` to the SI unit of ``quantity``.

    Parameters
    ----------
    quantity : str
        One of ``"pressure"``, ``"angle"``, ``"time"``, ``"voltage"``.
    unit : str or None
        Unit name as given; None means the SI unit.
    column : str, optional
        Column name used in the error message.

    Returns
    -------
    float
        Factor ``f`` with ``value_SI = f * value``.

    Raises
    ------
    InputError
        ``unit`` is unknown or belongs to another quantity; the message names the column and
        the accepted units.
    ValueError
        ``quantity`` is not a known quantity (a programming error).
    """
    factors = _factors(quantity)
    if unit is None:
        return 1.0
    if unit in factors:
        return factors[unit]
    where = f"column {column!r}: " if column is not None else ""
    accepted = ", ".join(factors)
    other = next((q for q, f in UNIT_FACTORS.items() if unit in f), None)
    if other is not None:
        problem = f"{unit!r} is {_article(other)} {other} unit, not a {quantity} unit"
    else:
        problem = f"unknown {quantity} unit {unit!r}"
    raise InputError(f"{where}{problem}; accepted {quantity} units: {accepted}")


def to_si(
    values: ArrayLike, quantity: str, unit: str | None, *, column: str | None = None
) -> NDArray[np.float64]:
    """Convert values given in ``unit`` to the SI unit of ``quantity``.

    Parameters
    ----------
    values : array_like
        Numbers in ``unit``.
    quantity : str
        One of ``"pressure"`` (to Pa), ``"angle"`` (to rad), ``"time"`` (to s),
        ``"voltage"`` (to V).
    unit : str or None
        Unit of ``values``; None means the values are already SI.
    column : str, optional
        Column name used in the error message.

    Returns
    -------
    numpy.ndarray of float64
        The values in SI units (a new array).

    Raises
    ------
    InputError
        Unknown unit or unit of another quantity (see `unit_factor`).
    """
    factor = unit_factor(quantity, unit, column=column)
    out = np.array(values, dtype=np.float64)
    if factor != 1.0:
        out *= factor
    return out


def _factors(quantity: str) -> Mapping[str, float]:
    try:
        return UNIT_FACTORS[quantity]
    except KeyError:
        raise ValueError(
            f"unknown quantity {quantity!r}; known: {', '.join(UNIT_FACTORS)}"
        ) from None


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"

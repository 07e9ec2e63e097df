"""Range checks of a log's pressures and commands (docs/rig-logs.md, "What makes a log
usable"), with the sensor tolerance at vacuum ("Readings at vacuum").

A chamber at vacuum (-1 bar gauge) read by a noisy transducer shows a little below
-1 bar: readings down to -1 bar minus the rig's ``sensors.vacuum_tolerance`` are valid
readings at vacuum (the preprocessing counts them as cavitation samples and excludes
them from fitting); :func:`vacuum_notice` reports them. Readings beyond, or at 100 MPa
and above, are errors; when the column's values would all be in range in another
pressure unit, the message says so (a unit mistake).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pvtool.identify.readers.source import Source, plural
from pvtool.identify.readers.units import SI_UNITS, UNIT_FACTORS, unit_factor

VACUUM = -1e5
"""Gauge pressure of vacuum, Pa (-1 bar)."""

PRESSURE_MAX = 1e8
"""Highest physical gauge pressure, Pa (100 MPa, exclusive)."""

UNIT_HINT_SHARE = 0.01
"""Share of out-of-range rows from which another unit that fits all values is hinted (a
single spike is not a unit mistake)."""


def pressure_bounds(tolerance: float) -> tuple[float, float]:
    """Open interval of valid gauge pressure readings, Pa, for a sensor tolerance (Pa)."""
    return VACUUM - tolerance, PRESSURE_MAX


def check_range(src: Source, si: NDArray[np.float64], raw: NDArray[np.float64],
                rows: NDArray[np.intp], name: str, unit: str | None,
                bounds: tuple[float, float], quantity: str) -> None:
    """Check the SI values ``si`` (``raw``: as read, in ``unit``) of column ``name``
    against ``bounds`` (open for pressure, closed for voltage); ``rows`` are the data row
    positions of the values. InputError naming the first row out of range."""
    low, high = bounds
    if quantity == "pressure":
        ok = (si > low) & (si < high)
        text = "outside the physical range ({lo} {u}, {hi} {u}) gauge"
    else:
        ok = (si >= low) & (si <= high)
        text = "outside the valve command range [{lo} {u}, {hi} {u}]"
    if ok.all():
        return
    shown = unit or SI_UNITS[quantity]
    factor = unit_factor(quantity, unit)
    k = int(np.argmax(~ok))
    n_bad = int((~ok).sum())
    where = text.format(lo=f"{low / factor:.6g}", hi=f"{high / factor:.6g}", u=shown)
    problem = f"{quantity} {raw[k]:.9g} {shown} {where}; {plural(n_bad, 'row')} out of range"
    if quantity == "pressure" and si[k] <= low:
        problem += (f" (below vacuum, -1 bar gauge, by more than the sensor tolerance "
                    f"{(VACUUM - low) / 1e5:.3g} bar)")
    if quantity == "pressure" and n_bad >= UNIT_HINT_SHARE * si.size:
        problem += _unit_hint(raw, shown, bounds)
    raise src.error(name, src.rows(int(rows[k])), problem)


def _unit_hint(raw: NDArray[np.float64], unit: str, bounds: tuple[float, float]) -> str:
    """``"; all values would be in range in kPa or Pa: is the unit right?"`` or ``""``."""
    low, high = bounds
    finite = raw[np.isfinite(raw)]
    if finite.size < raw.size:
        return ""
    fits = [u for u, f in sorted(UNIT_FACTORS["pressure"].items(), key=lambda kv: -kv[1])
            if u != unit and bool(np.all((finite * f > low) & (finite * f < high)))]
    if not fits:
        return ""
    return (f"; all values of the column would be in range in {' or '.join(fits[:2])}: "
            f"is the unit {unit} right?")


def vacuum_notice(column: str, si: NDArray[np.float64], raw: NDArray[np.float64],
                  unit: str | None, tolerance: float) -> str | None:
    """The notice of the readings below vacuum within the tolerance (Pa) of a column
    (``column``: its text, ``column 'P1'``), or None."""
    below = si < VACUUM
    if not below.any():
        return None
    k = int(np.argmin(si))
    shown = unit or SI_UNITS["pressure"]
    return (f"{column}: {plural(int(below.sum()), 'reading')} below vacuum (-1 bar "
            f"gauge), lowest {raw[k]:.6g} {shown}, within the sensor tolerance "
            f"{tolerance / 1e5:.3g} bar: taken as readings at vacuum (cavitation)")

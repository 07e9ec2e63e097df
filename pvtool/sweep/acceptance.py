"""The acceptance figures of the robustness corners: the bounds a controller is to meet
on every corner plant (data/sweeps/corners.toml: the slow and fast moves, 0 and 25 kg),
each on a column of the sweep's results (:data:`pvtool.sweep.run.METRICS`).

A failed run meets none. A metric that is empty for a run that ran (the off-side
deviation of a four-way valve, the estimate swings of a controller without estimates)
does not apply to it and is met.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bound:
    """An acceptance bound: the results ``column`` (SI units) must be below ``limit``
    (``strict``) or at most ``limit``; ``label``, ``unit`` and ``scale`` (SI to the
    shown unit) for tables."""

    column: str
    limit: float
    strict: bool
    label: str
    unit: str
    scale: float = 1.0

    def met(self, values: np.ndarray) -> np.ndarray:
        """Which of ``values`` (SI units; NaN where the metric does not apply) meet the
        bound."""
        v = np.asarray(values, dtype=float)
        ok = v < self.limit if self.strict else v <= self.limit
        return ok | np.isnan(v)

    @property
    def text(self) -> str:
        """The bound as shown: ``< 10 mrad``, ``<= 15``."""
        unit = "" if self.unit == "-" else f" {self.unit}"
        return f"{self._limit}{unit}"

    @property
    def heading(self) -> str:
        """A table header: ``max |z1| (mrad; < 10)``, ``switches (<= 15)``."""
        unit = "" if self.unit == "-" else f"{self.unit}; "
        return f"{self.label} ({unit}{self._limit})"

    @property
    def _limit(self) -> str:
        return f"{'<' if self.strict else '<='} {self.limit * self.scale:g}"


#: The bounds, in the order tables show them: max |z1| below the paper's 10 mrad; the
#: off-side pressure within 50 kPa RMS and 300 kPa of P0 while tracking; at most 15
#: mode switches and 2 modes shorter than 10 ms per move; less than 1 J from the supply
#: in the last second of the final hold; no estimate swinging from one projection bound
#: to the other more than twice.
ACCEPTANCE = (
    Bound("max_abs_z1", 0.01, True, "max |z1|", "mrad", 1e3),
    Bound("offside_dev_rms", 50e3, True, "off-side RMS", "kPa", 1e-3),
    Bound("offside_dev_max", 300e3, True, "off-side max", "kPa", 1e-3),
    Bound("n_switches", 15, False, "switches", "-"),
    Bound("n_short_modes", 2, False, "short modes", "-"),
    Bound("E_supply_final_hold", 1.0, True, "final-hold energy", "J"),
    Bound("estimate_swings", 2, False, "estimate swings", "-"),
)


def meets_all(status: np.ndarray, columns: dict[str, np.ndarray]) -> np.ndarray:
    """Which runs meet every bound of :data:`ACCEPTANCE`.

    Parameters
    ----------
    status : numpy.ndarray
        Each run's status (``ok`` or ``failed``).
    columns : dict
        Results column -> values (SI units), at least those of :data:`ACCEPTANCE`.

    Returns
    -------
    numpy.ndarray
        True for a run that ran and meets them all.
    """
    ok = np.asarray(status) == "ok"
    for b in ACCEPTANCE:
        ok &= b.met(columns[b.column])
    return ok

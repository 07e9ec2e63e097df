"""Figures of merit of one run, computed from its result frame (SI units).

:func:`run_metrics` returns a :class:`RunMetrics`; its fields (units in each field's
metadata) are None when the frame lacks the columns they need (no ``z1``: no tracking
figures; no ``mode``: no mode figures; no projection bounds given: no estimate swings),
and :meth:`RunMetrics.to_dict` leaves those out of ``metrics.json``.

The coordination figures a robustness study reads next to tracking: the off-side
pressure's deviation from P0 while tracking, the mode switches and the short modes
among them (a mode entered and left again within ``short_mode``, 10 ms), the supply
energy of the final hold (the run's last second: every trajectory ends with a hold of
more than 1 s, where a good controller draws next to nothing), and how often an adapted
estimate swings from one projection bound to the other (:func:`bound_crossings`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from pvtool.control.modes import MODE_NAMES, R3, WORKING_P2  # ids 1..9: T1..T6, R1..R3
from pvtool.control.settings import RegulatorSettings
from pvtool.errors import NumericalError
from pvtool.sim.energy import FRAME_COLUMNS as ENERGY_COLUMNS
from pvtool.sim.energy import PhaseEnergy, balance_error, energy_breakdown
from pvtool.sim.results import Columns, column

#: Off-side chamber of each mode: "P2", "P1" or None (R3: all valves closed).
OFFSIDE = {name: None if i == R3 else "P1" if i in WORKING_P2 else "P2"
           for i, name in enumerate(MODE_NAMES, start=1)}
#: Adapted estimates of the ARC controllers' logs: th1..th6 of the motion controller and
#: the active off-side regulator's [thb, thQ] as thp1, thp2.
ESTIMATES = ("th1", "th2", "th3", "th4", "th5", "th6", "thp1", "thp2")
#: The frame columns :func:`run_metrics` reads (``mode_name``, ``xs`` and the estimates
#: when present): a frame of only these gives the same metrics (a sweep keeps no more).
FRAME_COLUMNS = (*ENERGY_COLUMNS, "z1", "P1", "P2", "Pp", "mode", "mode_name", "xs",
                 *ESTIMATES)
#: Projection bounds (low, high) of estimates, by frame column (:data:`ESTIMATES`).
Bounds = Mapping[str, tuple[float, float]]
#: Share of a projection box's width within which an estimate counts as at a bound.
BOUND_BAND = 0.02
#: A mode interval shorter than this is a short mode (s).
SHORT_MODE = 0.01
#: The run's last stretch whose supply energy is the final hold's (s).
FINAL_HOLD = 1.0
#: Modes whose off-side chamber is the head end (P1).
_OFFSIDE_P1 = tuple(m for m in MODE_NAMES if OFFSIDE[m] == "P1")
#: Modes that draw no supply flow.
ENERGY_FREE = ("T3", "R1", "R3")
#: Tracking modes (the desired velocity is not zero); the others are regulation modes.
TRACKING_MODES = ("T1", "T2", "T3", "T4", "T5", "T6")
#: Tracking modes whose off-side chamber is held at P0 (the regenerative raise T6 holds
#: its rod chamber just above the head instead).
OFFSIDE_AT_P0 = ("T1", "T2", "T3", "T4", "T5")
#: Reference off-side pressure P0 (the ARC's default set pressure), Pa.
P0_DEFAULT = RegulatorSettings.P0


def mode_names(frame: Columns) -> np.ndarray:
    """Mode names per row, from ``mode_name`` or the numeric ``mode`` (1..9) column."""
    if "mode_name" in frame:
        return column(frame, "mode_name").astype(str)
    return np.asarray(MODE_NAMES)[_numeric_ids(frame) - 1]


def _numeric_ids(frame: Columns) -> np.ndarray:
    """Mode ids (1..9) from the numeric ``mode`` column, rounded and clipped."""
    return np.clip(np.rint(column(frame, "mode")).astype(int), 1, len(MODE_NAMES))


#: Mode id (1..9) of each name of :data:`MODE_NAMES`.
_MODE_ID = {name: i for i, name in enumerate(MODE_NAMES, start=1)}


def mode_ids(frame: Columns) -> np.ndarray:
    """Mode ids per row (1..9 as in :data:`MODE_NAMES`, 0 for a name that is not a mode),
    the rows of :func:`mode_names` as integers."""
    if "mode_name" in frame:
        return np.array([_MODE_ID.get(str(m), 0) for m in column(frame, "mode_name")],
                        dtype=int)
    return _numeric_ids(frame)


def _in_modes(ids: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """Rows whose mode (:func:`mode_ids`) is one of ``names``."""
    lut = np.zeros(len(MODE_NAMES) + 1, dtype=bool)
    lut[[_MODE_ID[m] for m in names]] = True
    return lut[ids]


def _m(unit: str, doc: str) -> Any:
    return field(default=None, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class RunMetrics:
    """Tracking, pressure and energy figures of one run (SI units in the metadata)."""

    duration: float = field(metadata={"unit": "s", "doc": "simulated time"})
    max_P1: float = field(metadata={"unit": "Pa", "doc": "highest head chamber pressure"})
    max_P2: float = field(metadata={"unit": "Pa", "doc": "highest rod chamber pressure"})
    E_supply: float = field(metadata={"unit": "J", "doc": "supply energy of the simulated "
                                                        "supply, integral of (Pp - Pt) Qs"})
    E_ls_anticipated: float = field(metadata={
        "unit": "J", "doc": "the paper's anticipated load-sensing energy: (fed chamber "
                            "pressure + margin, at most Ps) x Qs over this run"})
    W_mech: float = field(metadata={"unit": "J", "doc": "mechanical work on the load"})
    E_thr: float = field(metadata={"unit": "J", "doc": "valve throttling loss"})
    E_compw: float = field(metadata={"unit": "J", "doc": "compression work stored in the "
                                                       "fluid"})
    energy_balance_error: float = field(metadata={
        "unit": "-", "doc": "|E_supply - (W_mech + E_thr + E_compw - E_tank)| / "
                            "E_supply (pvtool.sim.energy)"})
    max_Pp: float = field(metadata={"unit": "Pa", "doc": "highest pump pressure"})
    energy_phases: tuple[PhaseEnergy, ...] = field(default=(), metadata={
        "unit": "J", "doc": "energy terms of the whole run and of each phase "
                            "(pvtool.sim.energy)"})
    max_abs_z1: float | None = _m("rad", "max |z1|, z1 = q - q_d")
    rms_z1: float | None = _m("rad", "RMS of z1")
    final_abs_z1: float | None = _m("rad", "|z1| at the end of the run")
    n_switches: int | None = _m("-", "number of mode changes")
    time_in_mode: dict[str, float] | None = _m("s", "time spent in each mode")
    energy_free_time: float | None = _m("s", "time in the modes that draw nothing from "
                                             "the supply (T3, R1, R3)")
    max_abs_z1_after_switch: float | None = _m("rad", "max |z1| within the window (0.3 s) "
                                                      "after each switch into a tracking "
                                                      "mode T1-T6 (entries into R1-R3, "
                                                      "where the boom is parked, do not "
                                                      "count); 0 when there is none")
    rms_z1_after_switch: float | None = _m("rad", "RMS of z1 over those windows")
    offside_dev_max: float | None = _m("Pa", "max |P_off - P0| while tracking in T1-T5 (T6 "
                                             "holds its off-side above the head; programmable "
                                             "valve only: a run with a spool, column xs, "
                                             "has no off-side regulation)")
    offside_dev_rms: float | None = _m("Pa", "RMS of |P_off - P0| while tracking (same)")
    n_short_modes: int | None = _m("-", "number of mode intervals shorter than short_mode "
                                        "(10 ms): a mode entered and left again within it")
    E_supply_final_hold: float | None = _m("J", "supply energy drawn in the run's last "
                                                "second (final_hold, 1 s), the end of the "
                                                "final hold; None for a shorter run")
    estimate_swings: int | None = _m("-", "the largest number of crossings of one adapted "
                                          "estimate from a projection bound to the other "
                                          "(within 2 % of the box width of one bound, "
                                          "later of the other), over the estimates whose "
                                          "bounds were given")
    estimate_swing_counts: dict[str, int] | None = _m("-", "those crossings per estimate "
                                                           "(th1..th6, thp1, thp2)")

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics`` object of metrics.json: every field that is not None (the
        phases as a list of objects)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if getattr(self, f.name) is not None}
        out["energy_phases"] = [p.to_dict() for p in self.energy_phases]
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunMetrics:
        """A :class:`RunMetrics` from :meth:`to_dict` output (unknown keys ignored)."""
        names = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in names}
        kw["energy_phases"] = tuple(PhaseEnergy.from_dict(p)
                                    for p in d.get("energy_phases") or ())
        return cls(**kw)

    @property
    def estimate_swings_of(self) -> str | None:
        """The estimate of :attr:`estimate_swings` (the first of the largest count), None
        when no estimate crossed its box."""
        counts = self.estimate_swing_counts or {}
        top = max(counts.values(), default=0)
        return next((k for k, n in counts.items() if n == top), None) if top else None

    def phase(self, name: str) -> PhaseEnergy | None:
        """The energy terms of phase ``name`` (``run`` for the whole run), if present."""
        return next((p for p in self.energy_phases if p.phase == name), None)


def _mode_metrics(frame: Columns, t: np.ndarray, dt: float, z1: np.ndarray | None,
                  P0: float, window: float, short_mode: float) -> dict[str, Any]:
    """The mode-dependent fields of :class:`RunMetrics`."""
    out: dict[str, Any] = {}
    ids = mode_ids(frame)
    switch = np.flatnonzero(ids[1:] != ids[:-1]) + 1
    out["n_switches"] = int(len(switch))
    # the modes entered and left within the run: from one switch to the next; the margin
    # keeps an interval of exactly short_mode (whole rows) out despite rounding of t
    held = t[switch[1:]] - t[switch[:-1]]
    out["n_short_modes"] = int(np.count_nonzero(held < short_mode - 1e-6 * dt))
    count = np.bincount(ids, minlength=len(MODE_NAMES) + 1)
    out["time_in_mode"] = {m: float(count[i] * dt) for m, i in _MODE_ID.items()}
    out["energy_free_time"] = float(_in_modes(ids, ENERGY_FREE).sum() * dt)
    tracking = _in_modes(ids, TRACKING_MODES)
    if z1 is not None:
        near = np.zeros(len(t), dtype=bool)
        n_win = int(round(window / dt)) if dt > 0 else 0
        for i in switch[tracking[switch]]:  # switches into T1-T6 only
            near[i:i + n_win] = True
        z1_near = z1[near]
        out["max_abs_z1_after_switch"] = float(np.max(np.abs(z1_near))) if len(z1_near) \
            else 0.0
        out["rms_z1_after_switch"] = float(np.sqrt(np.mean(z1_near**2))) if len(z1_near) \
            else 0.0
    P_off = np.where(_in_modes(ids, _OFFSIDE_P1), column(frame, "P1"), column(frame, "P2"))
    at_P0 = _in_modes(ids, OFFSIDE_AT_P0)
    if at_P0.any() and "xs" not in frame:
        dev = np.abs(P_off[at_P0] - P0)
        out["offside_dev_max"] = float(dev.max())
        out["offside_dev_rms"] = float(np.sqrt(np.mean(dev**2)))
    return out


def bound_crossings(x: np.ndarray, lo: float, hi: float, band: float = BOUND_BAND) -> int:
    """How often an estimate crosses its projection box from one bound to the other.

    Parameters
    ----------
    x : numpy.ndarray
        The estimate over the run (in its own unit).
    lo, hi : float
        Its projection bounds (the same unit), ``lo < hi``.
    band : float
        Share of the box width ``hi - lo`` within which ``x`` is at a bound (-).

    Returns
    -------
    int
        The number of times ``x``, last within the band of one bound, comes within the
        band of the other (0 for a box without width).
    """
    width = hi - lo
    if not width > 0:
        return 0
    x = np.asarray(x, dtype=float)
    side = np.where(x <= lo + band * width, -1, np.where(x >= hi - band * width, 1, 0))
    at = side[side != 0]
    return int(np.count_nonzero(at[1:] != at[:-1]))


def final_hold_energy(frame: Columns, final_hold: float = FINAL_HOLD) -> float | None:
    """Supply energy (J) drawn in the last ``final_hold`` seconds of a run frame.

    Parameters
    ----------
    frame : mapping of columns
        The run frame (``t`` in s, the cumulative ``E_supply`` in J).
    final_hold : float
        The stretch at the end of the run (s); every trajectory ends with a hold of more
        than 1 s, the default.

    Returns
    -------
    float or None
        ``E_supply(t_last) - E_supply(t_last - final_hold)`` (interpolated between rows),
        None without ``E_supply`` or for a run shorter than ``final_hold``.
    """
    t = column(frame, "t")
    if "E_supply" not in frame or len(t) < 2 or t[-1] - t[0] < final_hold:
        return None
    E = column(frame, "E_supply")
    return float(E[-1] - np.interp(t[-1] - final_hold, t, E))


def _swings(frame: Columns, bounds: Bounds) -> dict[str, Any]:
    """``estimate_swings`` and ``estimate_swing_counts`` of the estimates in ``bounds``
    that the frame logs (none of them: nothing)."""
    counts = {k: bound_crossings(column(frame, k), lo, hi)
              for k, (lo, hi) in bounds.items() if k in frame}
    if not counts:
        return {}
    return {"estimate_swings": max(counts.values()), "estimate_swing_counts": counts}


def run_metrics(frame: Columns, *, P0: float = P0_DEFAULT, window: float = 0.3,
                phases: bool = True, short_mode: float = SHORT_MODE,
                final_hold: float = FINAL_HOLD, bounds: Bounds | None = None) -> RunMetrics:
    """Tracking, pressure and energy figures of a run frame, or of its columns.

    Parameters
    ----------
    frame : mapping of columns
        A run frame (:mod:`pvtool.sim.results`; SI units), or the columns of
        :data:`FRAME_COLUMNS` of one.
    P0 : float
        The off-side set pressure the deviations are taken from (Pa).
    window : float
        The window after each switch into a tracking mode (s).
    phases : bool
        False: ``energy_phases`` has the whole run only (for a caller that reads no
        phase, a sweep).
    short_mode : float
        A mode interval shorter than this is a short mode (s).
    final_hold : float
        The run's last stretch whose supply energy is ``E_supply_final_hold`` (s).
    bounds : mapping or None
        The projection bounds ``(low, high)`` of the run controller's estimates by frame
        column (:func:`pvtool.sim.scenario.estimate_bounds_of`); None or empty: no
        estimate swings.

    Returns
    -------
    RunMetrics
    """
    t = column(frame, "t")
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out: dict[str, Any] = {"duration": float(t[-1] - t[0] + dt)}
    z1 = column(frame, "z1") if "z1" in frame else None
    if z1 is not None:
        out["max_abs_z1"] = float(np.max(np.abs(z1)))
        out["rms_z1"] = float(np.sqrt(np.mean(z1**2)))
        out["final_abs_z1"] = float(abs(z1[-1]))
    for k in ("P1", "P2", "Pp"):  # NaN skipped, as pandas' max does
        out[f"max_{k}"] = float(np.nanmax(column(frame, k)))
    energy = energy_breakdown(frame, dt, phases)
    run = energy[0]
    out.update(E_supply=run.E_supply, E_ls_anticipated=run.E_ls_anticipated,
               W_mech=run.W_mech, E_thr=run.E_thr, E_compw=run.E_compw,
               energy_balance_error=balance_error(run), energy_phases=energy)
    out["E_supply_final_hold"] = final_hold_energy(frame, final_hold)
    if "mode" in frame or "mode_name" in frame:
        out.update(_mode_metrics(frame, t, dt, z1, P0, window, short_mode))
    out.update(_swings(frame, bounds or {}))
    for name, value in out.items():  # a figure that overflowed is no result
        if isinstance(value, float) and not math.isfinite(value):
            raise NumericalError(f"simulation diverged at t = {t[-1]:.4f} s (the end): its "
                                 f"figure {name} = {value} is not finite")
    return RunMetrics(**out)


def summary_line(label: str, m: RunMetrics, wall: float) -> str:
    """One-line human summary of :func:`run_metrics` output."""
    parts = [label]
    if m.max_abs_z1 is not None:
        parts.append(f"max|z1| = {m.max_abs_z1 * 1e3:.3g} mrad, "
                     f"final |z1| = {m.final_abs_z1 * 1e3:.3g} mrad")
    parts.append(f"E_supply = {m.E_supply / 1e3:.3g} kJ (E_ls_anticipated = "
                 f"{m.E_ls_anticipated / 1e3:.3g} kJ)")
    rtf = m.duration / wall if wall > 0 else float("inf")
    parts.append(f"{m.duration:.3g} s simulated in {wall:.3g} s ({rtf:.0f}x real time)")
    return "; ".join(parts)

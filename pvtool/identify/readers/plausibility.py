"""The physics of a log against the rig file, before any fit (docs/rig-logs.md, "Units
that fit the rig").

The range checks of :mod:`~pvtool.identify.readers.ranges` take any reading between
vacuum and 100 MPa, so a pressure channel in bar labelled kPa (read 100x too low) passes
them and the fit then fails or identifies nothing. :func:`check_physics` compares what
the rig file fixes with what the log shows:

* the supply pressure (median) against the rig's ``supply.Ps`` (a load-sensing supply:
  between its standby pressure and its relief setting);
* the tank pressure (median) near 0 gauge: at most :data:`TANK_MAX`, or the rig's
  ``supply.Pt`` times :data:`MISMATCH_FACTOR`;
* the boom angle within the rig's range ``geometry.q_min .. q_max`` widened by
  :data:`ANGLE_MARGIN` of its span;
* the chamber pressures (99th percentile) below the rig's supply pressure times the area
  ratio ``A1/A2`` (a closed rod chamber intensifies the head pressure) times
  :data:`MISMATCH_FACTOR`;
* the chamber pressures against the boom's equation of motion, Eq. (2): at rest the
  head pressure holds the boom, ``P1 A1 - P2 A2 = (Gc0 cos q + mL g lg(q)) / x'(q)``
  (:func:`pvtool.model.arm.holding_load_force`), and moving the inertia and damping
  torques add to that. The factor each chamber's readings need, fitted by least squares
  over the log, must lie within :data:`MISMATCH_FACTOR` of 1. Without ``payload_kg`` the
  payload is unknown: only readings too low to hold the empty boom, or the two chambers
  at odds, are refused.

A mismatch beyond :data:`MISMATCH_FACTOR` (3: any mix-up of bar, kPa, MPa, psi and Pa is a
factor of 6.9 or more) is an InputError naming the file, the channel, the unit it was read
as and the unit that would fit. :func:`rate_notices` warns when a channel recorded at a
lower rate than the time base limits the identification.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_filter

from pvtool.errors import InputError
from pvtool.identify.readers.riglog import RigLog
from pvtool.identify.readers.units import UNIT_FACTORS
from pvtool.model.arm import boom_gravity_torque, inertia, payload_lever
from pvtool.model.kinematics import lever_arm
from pvtool.model.params import Rig

MISMATCH_FACTOR = 3.0
"""Largest factor between what a log shows and what the rig file implies; beyond it the
channel's unit is taken as wrong."""

TANK_MAX = 5.0e5
"""Highest median tank pressure, Pa gauge (5 bar: a return line's back pressure is a few
bar), unless the rig file's ``supply.Pt`` times :data:`MISMATCH_FACTOR` is higher."""

ANGLE_MARGIN = 0.5
"""Share of the rig's angle span ``q_max - q_min`` a log may go beyond either end."""

CAVITATION = -0.3e5
"""Chamber pressure, Pa gauge, below which samples are left out of the balance."""

SMOOTHING_S = 0.05
"""Window of the Savitzky-Golay filter (cubic) of the angle's rates, s."""

COMMAND_STEP_SHARE = 0.5
"""Largest sample time of a resampled command channel, as a share of the valves' time
constant ``1/wv``, without a warning."""

COND_MAX = 30.0
"""Largest condition number (columns normalised) at which the factors of the two chambers
are told apart; above it (the chambers move together) one factor is fitted for both."""

_Array = NDArray[np.float64]


def check_physics(log: RigLog, rig: Rig) -> list[str]:
    """Check ``log`` (SI) against ``rig`` (module docstring); the notices of checks that
    could not be made. InputError naming the file, the channel and the unit that fits."""
    d = {c: log.data[c].to_numpy() for c in ("q2", "P1", "P2", "Ps", "Pt")}
    ps_ref = _supply_reference(rig)
    if "Ps" in log.units:
        _check_supply(log, rig, float(np.median(d["Ps"])))
    if "Pt" in log.units:
        high = max(TANK_MAX, MISMATCH_FACTOR * abs(rig.supply.Pt))
        _check_level(log, "Pt", float(np.median(d["Pt"])), (-1e5, high),
                     f"tank pressure, median {{value}}, above {_bar(high)} gauge (a return "
                     f"line's back pressure is a few bar; rig file supply.Pt = "
                     f"{_bar(rig.supply.Pt)})", max(rig.supply.Pt, 1e5))
    if "q2" in log.units:
        _check_angle(log, rig, d["q2"])
    ratio = max(1.0, rig.cylinder.A1 / rig.cylinder.A2)
    for c in ("P1", "P2"):
        if c in log.units:
            high = MISMATCH_FACTOR * ratio * ps_ref
            _check_level(log, c, float(np.percentile(d[c], 99)), (-1e5, high),
                         f"chamber pressure, 99th percentile {{value}}, above {_bar(high)} "
                         f"(the rig's supply {_bar(ps_ref)} x A1/A2 {ratio:.3g} x "
                         f"{MISMATCH_FACTOR:g})", ps_ref)
    if "P1" in log.units or "P2" in log.units:
        return _check_balance(log, rig)
    return []


def _supply_reference(rig: Rig) -> float:
    """The highest supply pressure of the rig file, Pa."""
    s = rig.supply
    if s.model == "load-sensing" and math.isfinite(s.P_max):
        return max(s.Ps, s.P_max)
    return s.Ps


def _check_supply(log: RigLog, rig: Rig, median: float) -> None:
    s = rig.supply
    if s.model == "load-sensing":
        low, high = s.P_standby / MISMATCH_FACTOR, _supply_reference(rig) * MISMATCH_FACTOR
        what = (f"outside the rig file's load-sensing standby {_bar(s.P_standby)} to "
                f"relief setting {_bar(_supply_reference(rig))}")
    else:
        low, high = s.Ps / MISMATCH_FACTOR, s.Ps * MISMATCH_FACTOR
        ratio = median / s.Ps
        what = (f"is {1 / ratio:.3g} x below" if 0 < ratio < 1 else f"is {ratio:.3g} x" if
                ratio > 0 else "is not") + f" the rig file's supply.Ps = {_bar(s.Ps)}"
    _check_level(log, "Ps", median, (low, high), f"supply pressure, median {{value}}, "
                 f"{what}", s.Ps)


def _check_level(log: RigLog, signal: str, value: float, bounds: tuple[float, float],
                 what: str, target: float) -> None:
    """InputError when the statistic ``value`` (Pa) of ``signal`` is outside ``bounds``;
    ``what`` describes it (``{value}`` is the value in the unit read), ``target`` (Pa)
    picks the fitting unit when several do."""
    low, high = bounds
    if low <= value <= high:
        return
    unit = log.units[signal]
    shown = f"{value / UNIT_FACTORS['pressure'][unit]:.4g} {unit}"
    fit = _fitting_unit(unit, [value], bounds, target)
    raise _mismatch(log, signal, what.format(value=shown), fit)


def _check_angle(log: RigLog, rig: Rig, q: _Array) -> None:
    g = rig.geometry
    margin = ANGLE_MARGIN * (g.q_max - g.q_min)
    low, high = g.q_min - margin, g.q_max + margin
    lo, hi = (float(x) for x in np.percentile(q, [1, 99]))
    unit = log.units["q2"]
    if low <= lo and hi <= high:
        # a single sample far out (a glitch, 1e308) is no unit mix-up but no angle either
        bad = np.flatnonzero((q < 2 * low - g.q_max) | (q > 2 * high - g.q_min))
        if bad.size:
            f = UNIT_FACTORS["angle"][unit]
            raise InputError(f"{log.path}: column 'q2' ({unit}): {bad.size} sample(s) "
                             f"out of any boom angle, the first {q[bad[0]] / f:.4g} {unit} "
                             f"at t = {log.data['t'].iloc[bad[0]]:.6g} s; remove the rows "
                             "or fix the logger")
        return
    f = UNIT_FACTORS["angle"][unit]
    fits = [u for u, fu in UNIT_FACTORS["angle"].items() if u != unit
            and low <= lo * fu / f and hi * fu / f <= high]
    raise _mismatch(log, "q2", f"boom angle from {lo / f:.4g} to {hi / f:.4g} {unit} (1st "
                    f"to 99th percentile), beyond the rig's range geometry.q_min .. q_max = "
                    f"{g.q_min:.3g} .. {g.q_max:.3g} rad by more than {ANGLE_MARGIN:g} of its "
                    f"span", fits[0] if fits else None)


def _fitting_unit(unit: str, values: list[float], bounds: tuple[float, float],
                  target: float) -> str | None:
    """Another pressure unit in which every one of ``values`` (Pa as read in ``unit``)
    falls within ``bounds``, the one nearest ``target`` (Pa); None if none."""
    factors = UNIT_FACTORS["pressure"]
    f = factors[unit]
    fits = [(abs(math.log(max(abs(values[0] * fu / f), 1e-30) / max(abs(target), 1e-30))), u)
            for u, fu in factors.items()
            if u != unit and all(bounds[0] <= v * fu / f <= bounds[1] for v in values)]
    return min(fits)[1] if fits else None


def _mismatch(log: RigLog, signal: str, problem: str, fit: str | None) -> InputError:
    """The one-line error of a channel whose values do not fit the rig."""
    name, label = log.channels[signal]
    unit = log.units[signal]
    if fit is not None:
        fix = (f"its values fit in {fit}: give the channel's unit as {fit} (in a channel "
               f'map: {signal} = {{ channel = "{name}", unit = "{fit}" }})')
    else:
        fix = ("no unit fits: check that the channel is the signal and that the rig file is "
               "this rig's")
    same = [c for c in ("P1", "P2", "Ps", "Pt") if c != signal and log.units.get(c) == unit
            and signal in ("P1", "P2", "Ps", "Pt")]
    also = f"; the file's {', '.join(same)} are read as {unit} too" if same and fit else ""
    return InputError(f"{log.path}: {label}: read as {unit}, {problem} (more than a "
                      f"factor {MISMATCH_FACTOR:g}): {fix}{also}")


def _bar(p: float) -> str:
    return f"{p / 1e5:.4g} bar"


def _check_balance(log: RigLog, rig: Rig) -> list[str]:
    """The chamber pressures against Eq. (2) (module docstring)."""
    known = log.payload_kg is not None
    fitted = balance_factors(log, rig, log.payload_kg or 0.0)
    if fitted is None:
        return ["too few samples without cavitation to check the chamber pressures against "
                "the boom's equation of motion"]
    pair, common, cond = fitted
    F = MISMATCH_FACTOR

    def off(k: float) -> bool:
        return not k > 0.0 or k > F or (known and k < 1.0 / F)

    apart = cond <= COND_MAX
    factors = dict(zip(("P1", "P2"), pair if apart else (common, common), strict=True))
    bad = [c for c, k in factors.items() if off(k)] if apart or off(common) else []
    if apart and not bad and not known and not 1.0 / F <= pair[0] / pair[1] <= F:
        bad = [max(factors, key=lambda c: abs(math.log(factors[c])))]
    bad = [c for c in bad if c in log.units]
    if not bad:
        return []
    c, k = bad[0], factors[bad[0]]
    payload = f"payload {log.payload_kg:g} kg" if known else "no payload (none given)"
    together = "" if apart else (" (with the other chamber: the two move together, so "
                                 "their factors are not told apart)")
    unit = log.units[c]
    fit = _fitting_unit(unit, [1.0], (k / F, k * F), k) if k > 0.0 else None
    problem = (f"the boom's equation of motion (Eq. (2): the rig file's arm.Gc0 = "
                      f"{rig.arm.Gc0:g} N m, cylinder areas and geometry, {payload}) needs "
                      f"the channel's readings x {k:.3g}{together}")
    raise _mismatch(log, c, problem, fit)


def balance_factors(log: RigLog, rig: Rig, payload_kg: float
                    ) -> tuple[NDArray[np.float64], float, float] | None:
    """The factors ``(k1, k2)`` by which the head and rod pressures of ``log`` would have
    to be multiplied to satisfy Eq. (2) with ``payload_kg`` on the arm (least squares
    over the samples without cavitation), the one factor of both together, and the
    condition number of the two-factor fit (columns normalised); None with too few
    samples."""
    dt = log.sample_time
    q = log.data["q2"].to_numpy()
    window = max(int(round(SMOOTHING_S / dt)) | 1, 5)
    if q.size < 2 * window:
        return None
    qs = savgol_filter(q, window, 3)
    qd = savgol_filter(q, window, 3, deriv=1, delta=dt)
    qdd = savgol_filter(q, window, 3, deriv=2, delta=dt)
    a = rig.arm
    torque = (inertia(a, payload_kg) * qdd + boom_gravity_torque(qs, a)
              + payload_kg * a.g * payload_lever(qs, a) + a.Df * qd)
    xp = lever_arm(qs, rig.geometry)
    P1, P2 = log.data["P1"].to_numpy(), log.data["P2"].to_numpy()
    ok = (P1 > CAVITATION) & (P2 > CAVITATION)
    ok[:window] = ok[-window:] = False
    X = np.column_stack([xp * P1 * rig.cylinder.A1, -xp * P2 * rig.cylinder.A2])[ok]
    if X.shape[0] < 2 * window or not np.all(np.isfinite(X)):
        return None
    norms = np.linalg.norm(X, axis=0)
    if not np.all(norms > 0.0):
        return None
    sv = np.linalg.svd(X / norms, compute_uv=False)
    k = np.linalg.lstsq(X, torque[ok], rcond=None)[0]
    both = X.sum(axis=1)
    common = float(both @ torque[ok] / (both @ both)) if both @ both > 0 else math.nan
    return k, common, float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


def rate_notices(log: RigLog, rig: Rig, window_s: float, order: int) -> list[str]:
    """Warnings of the channels resampled from a rate that limits the identification:
    commands with a sample time above :data:`COMMAND_STEP_SHARE` of the valves' time
    constant ``1/wv`` (their changes are placed only to a sample time), and an angle or
    chamber pressure with fewer samples in the Savitzky-Golay window ``window_s`` (s) than
    its polynomial of ``order`` needs (``order + 2``: their rates come from the straight
    lines between samples)."""
    out = []
    tau = 1.0 / rig.valve_dynamics.wv
    slow = {c: r for c, r in log.rates.items() if c.startswith("v")
            and 1.0 / r > COMMAND_STEP_SHARE * tau}
    if slow:
        r = min(slow.values())
        out.append(f"warning: commands {', '.join(slow)} recorded at {r:.4g} Hz limit the "
                   f"identification: a command change is placed only to {1e3 / r:.3g} ms, "
                   f"{1.0 / (r * tau):.2g} x the valves' time constant 1/wv = "
                   f"{1e3 * tau:.3g} ms; exact if the drivers got the commands at "
                   f"{r:.4g} Hz, else log them at the controller's rate")
    need = order + 2
    for c in ("q2", "P1", "P2"):
        r = log.rates.get(c)
        if r is not None and window_s * r < need:
            out.append(f"warning: {log.channels[c][1]} recorded at {r:.4g} Hz limits the "
                       f"identification: {window_s * r:.2g} samples in the "
                       f"{1e3 * window_s:.3g} ms Savitzky-Golay window, its rates need "
                       f"{need}: log it at {need / window_s:.4g} Hz or more (or widen "
                       "preprocess.sg_window_s)")
    return out

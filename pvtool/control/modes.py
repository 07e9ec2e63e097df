"""Working-mode selection of the programmable valve, Tables 1 and 2 (docs/control.md,
"Working modes").

Tracking modes (desired cylinder velocity ``xd' != 0``):

====  =====  =====================  ================================  ============
mode  xd'    P_Lda, P1 vs P2        valves                            working side
====  =====  =====================  ================================  ============
T1    > 0    P_Lda > 0              Q1 = Qv2, Q2 = Qv5                P1
T2    > 0    P_Lda < 0              Q1 = Qv2 - Qv3, Q2 = -Qv3         P2
T3    < 0    P_Lda > 0, P1 > P2     Q1 = -Qv3, Q2 = -Qv3 + Qv5        P1
T4    < 0    P_Lda > 0, P1 <= P2    Q1 = -Qv1, Q2 = -Qv4              P1
T5    < 0    P_Lda < 0              Q1 = -Qv1, Q2 = -Qv4              P2
====  =====  =====================  ================================  ============

Regulation modes (``xd' = 0``), from the cylinder position error ``x - xd`` (m): R1 if
``x - xd > eps`` (valves as T3), R2 if ``x - xd < -eps`` (valves as T1), R3 otherwise
(all valves closed).

Every condition has a hysteresis band (:class:`ModeThresholds`); inside a band the
previous mode decides, so the previous mode is part of the controller state. Mode ids are
1..8 for T1..T5, R1..R3 (:data:`MODE_NAMES`). :func:`select_mode` works on floats (returns
an ``int``) and on CasADi SX (returns an SX expression); its inputs come as a
:class:`ModeInputs`.

Conditions are added to Table 2, each found necessary in closed-loop simulation:

* R3 (all valves shut) is entered only when the cylinder is at rest
  (``|x' qd| < v_rest``); shutting the valves on a moving boom stops it on the trapped
  oil and lets the expanding chamber cavitate.
* Once in R1/R2, the swap between them follows the sign of the head flow ``Q1M`` the
  motion controller asks for (beyond ``+-Q_band``) rather than the sign of ``x - xd``:
  R1 can only let oil out of the head chamber and R2 only let it in, so a choice by
  position alone leaves the controller without the flow it needs while the boom still
  moves (an overshoot at the end of a fast move grew into a limit cycle that way). At
  rest the two choices coincide.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from pvtool.model import ops

#: Mode names by id - 1: ids 1..5 are T1..T5, 6..8 are R1..R3.
MODE_NAMES = ("T1", "T2", "T3", "T4", "T5", "R1", "R2", "R3")

T1, T2, T3, T4, T5, R1, R2, R3 = range(1, 9)

#: Modes whose working side is the rod chamber (P2); the off-side is P1. In every other
#: mode the working side is the head chamber (P1).
WORKING_P2 = (T2, T5)


@dataclass(frozen=True)
class ModeThresholds:
    """Switching thresholds, each with a hysteresis band (SI units).

    Parameters
    ----------
    v_on, v_off : float
        Desired cylinder speed |xd'| (m/s) above which a move starts (``v_on``) and
        below which it ends (``v_off`` < ``v_on``).
    F_band : float
        Half-width (N) of the band around P_Lda = 0 inside which the previous load sign
        holds. 300 N (about 0.15 MPa on the head area): with 50 N the fast lowering with
        25 kg, where P_Lda passes near zero during the 5 rad/s^2 start, switched T3 -> T5
        at full flow and the rod chamber cavitated while v4 was still opening.
    dP_band : float
        Half-width (Pa) of the band around P1 = P2 inside which T3/T4 holds.
    eps_lo, eps_hi : float
        Position error |x - xd| (m) below which regulation closes all valves (R3,
        ``eps_lo``) and above which it opens them again (``eps_hi`` > ``eps_lo``);
        5e-5 m is about 0.23 mrad of boom angle on the nominal rig, which bounds the
        final error.
    v_rest : float
        Cylinder speed |x' qd| (m/s) below which R3 may be entered: closing all valves
        on a moving boom would stop it on the trapped oil and let the expanding chamber
        cavitate. Once in R3 only ``eps_hi`` leads out.
    Q_band : float
        Head-flow request (m^3/s) beyond which R1 and R2 swap (see :func:`select_mode`);
        1e-6 let them chatter at 20 Hz in holds with a 15 % flow-map error, 1e-5 kept a
        valve shut too long after the fast raise with 25 kg.
    load_sign_robust : float
        Load sign from P_Lda (0, Table 1) or from the whole desired load force P_Ld (1).
    dwell : float
        Least time (s) in a mode before another is chosen: a switch re-plans the valves,
        and one that undoes itself before the valves have followed (their lag is
        2 zv / wv = 5.8 ms on the nominal rig, 9.7 ms at 0.6x their bandwidth) only
        excites the pressures. 10 ms: about one lag of valves 40 % slower than the
        model's.
    settle : float
        Least time (s) in R3 before regulation may open the valves again. R3 is entered
        at rest, but the boom then swings on the trapped oil (about 9 Hz on the nominal
        rig) around the position the trapped pressures hold; leaving R3 at the first
        swing beyond ``eps_hi`` restarted the regulation and the R1/R2/R3 cycle in holds
        with friction and deadband errors. 0.2 s: about two periods of that swing. A
        move (``v_on``) leaves R3 at once.
    """

    v_on: float = field(default=2.0e-4, metadata={
        "unit": "m/s", "doc": "desired cylinder speed above which a move starts"})
    v_off: float = field(default=1.0e-4, metadata={
        "unit": "m/s", "doc": "desired cylinder speed below which a move ends"})
    F_band: float = field(default=300.0, metadata={
        "unit": "N", "doc": "half-width of the band around P_Lda = 0"})
    dP_band: float = field(default=5.0e4, metadata={
        "unit": "Pa", "doc": "half-width of the band around P1 = P2 (T3/T4)"})
    eps_lo: float = field(default=1.0e-4, metadata={
        "unit": "m", "doc": "position error below which regulation closes all valves (R3)"})
    eps_hi: float = field(default=2.0e-4, metadata={
        "unit": "m", "doc": "position error above which R3 opens again"})
    v_rest: float = field(default=1.0e-3, metadata={
        "unit": "m/s", "doc": "cylinder speed below which R3 may be entered"})
    Q_band: float = field(default=3.0e-6, metadata={
        "unit": "m^3/s", "doc": "head-flow request beyond which R1 and R2 swap"})
    load_sign_robust: float = field(default=1.0, metadata={
        "unit": "-", "doc": "load sign from P_Lda (0, Table 1) or the whole desired load "
                            "force P_Ld with its robust part (1)"})
    dwell: float = field(default=0.010, metadata={
        "unit": "s", "doc": "least time in a mode before another is chosen"})
    settle: float = field(default=0.2, metadata={
        "unit": "s", "doc": "least time in R3 before regulation opens the valves again"})


def _sym(*args: Any) -> bool:
    return ops.is_symbolic(*args)


def _and(*c: Any) -> Any:
    out = c[0]
    for x in c[1:]:
        out = ca.logic_and(out, x) if _sym(out, x) else np.logical_and(out, x)
    return out


def _or(*c: Any) -> Any:
    out = c[0]
    for x in c[1:]:
        out = ca.logic_or(out, x) if _sym(out, x) else np.logical_or(out, x)
    return out


def _not(c: Any) -> Any:
    return ca.logic_not(c) if _sym(c) else np.logical_not(c)


def is_mode(mode: Any, ids: tuple[int, ...]) -> Any:
    """True where ``mode`` is one of ``ids`` (floats or SX)."""
    return _or(*[mode == i for i in ids])


@dataclass(frozen=True)
class ModeInputs:
    """The conditions of one control period that the mode selection looks at (floats or
    CasADi SX).

    Parameters
    ----------
    xd_vel : desired cylinder velocity x'(q_d) qd_d (m/s); only its sign and size
        against the thresholds matter, so a sign (+1, 0, -1) passed with ``v_on < 1``
        works as well
    P_Lda : adaptive part of the desired load force (N), Eq. (16)
    P1, P2 : chamber pressures (Pa)
    x_err : cylinder position error x_L(q) - x_L(q_d) (m)
    x_vel : measured cylinder velocity x'(q) qd (m/s); R3 is entered only when
        |x_vel| < ``v_rest`` (Table 2 has no such condition; see
        :class:`ModeThresholds`)
    Q1M : head-side flow (m^3/s) the motion controller asks for with working side P1;
        in R1 (outflow only) a request above ``Q_band`` switches to R2 and in R2
        (inflow only) one below ``-Q_band`` to R1 (Table 2 picks R1/R2 by the sign of
        x - xd alone, which leaves the controller without the flow it needs when the
        boom moves, e.g. after an overshoot)
    age : time (s) the previous mode has been held (:attr:`ModeThresholds.dwell`,
        :attr:`ModeThresholds.settle`); the default, long ago, applies no dwell
    """

    xd_vel: Any
    P_Lda: Any
    P1: Any
    P2: Any
    x_err: Any
    x_vel: Any = 0.0
    Q1M: Any = 0.0
    age: Any = 1.0e9


def select_mode(prev_mode: Any, inputs: ModeInputs, th: ModeThresholds) -> Any:
    """Mode id (1..8) from the previous mode and the current conditions.

    Parameters
    ----------
    prev_mode : mode id of the previous control period (1..8)
    inputs : the conditions of this period (:class:`ModeInputs`)
    th : thresholds and hysteresis bands

    Returns
    -------
    int, numpy array of int or SX
        Mode id 1..8 (:data:`MODE_NAMES`).
    """
    xd_vel, P_Lda, P1, P2 = inputs.xd_vel, inputs.P_Lda, inputs.P1, inputs.P2
    x_err, x_vel, Q1M = inputs.x_err, inputs.x_vel, inputs.Q1M
    prev = prev_mode
    prev_up = is_mode(prev, (T1, T2))
    prev_down = is_mode(prev, (T3, T4, T5))
    up = _or(xd_vel > th.v_on, _and(prev_up, xd_vel > th.v_off))
    down = _and(_not(up), _or(xd_vel < -th.v_on, _and(prev_down, xd_vel < -th.v_off)))
    # Load sign: outside the band by P_Lda, inside it the previous tracking mode's sign.
    prev_pos = is_mode(prev, (T1, T3, T4))
    prev_neg = is_mode(prev, (T2, T5))
    in_band = ops.fabs(P_Lda) <= th.F_band
    pos = _or(P_Lda > th.F_band,
              _and(in_band, _or(prev_pos, _and(_not(prev_neg), P_Lda >= 0))))
    # P1 against P2 (T3 / T4).
    dP = P1 - P2
    dP_in = ops.fabs(dP) <= th.dP_band
    p1_high = _or(dP > th.dP_band,
                  _and(dP_in, _or(prev == T3, _and(prev != T4, dP > 0))))
    # Regulation: R3 is left beyond eps_hi and entered below eps_lo, at rest only; the
    # way into R1/R2 is by the sign of x - xd, the way between them by the sign of the
    # head flow the motion controller asks for.
    rest = ops.fabs(x_vel) < th.v_rest
    lo, hi = th.eps_lo, th.eps_hi
    ie = ops.if_else
    # from tracking inside the band while still moving: brake the motion (R2 feeds the
    # head side against a downward motion, R1 releases it against an upward one)
    band_moving = _and(_not(rest), ops.fabs(x_err) <= lo)
    r1_t = _or(x_err > lo, _and(band_moving, x_vel > 0))
    r2_t = _or(x_err < -lo, _and(band_moving, x_vel <= 0))
    settled = _and(rest, ops.fabs(x_err) <= lo)
    r2_r1 = _and(_not(settled), Q1M > th.Q_band)
    r1_r1 = _and(_not(settled), _not(r2_r1))
    r1_r2 = _and(_not(settled), Q1M < -th.Q_band)
    r2_r2 = _and(_not(settled), _not(r1_r2))
    r1 = ie(prev == R1, r1_r1, ie(prev == R2, r1_r2, ie(prev == R3, x_err > hi, r1_t)))
    r2 = ie(prev == R1, r2_r1, ie(prev == R2, r2_r2, ie(prev == R3, x_err < -hi, r2_t)))
    reg = ie(r1, R1 + 0.0 * x_err, ie(r2, R2 + 0.0 * x_err, R3 + 0.0 * x_err))
    down_mode = ie(pos, ie(p1_high, T3 + 0.0 * dP, T4 + 0.0 * dP), T5 + 0.0 * dP)
    up_mode = ie(pos, T1 + 0.0 * dP, T2 + 0.0 * dP)
    mode = ie(up, up_mode, ie(down, down_mode, reg))
    # dwell: the previous mode holds until it is dwell old; R3 until it is settle old
    # unless a move starts
    age = inputs.age
    hold_r3 = _and(prev == R3, _not(up), _not(down), age < th.settle)
    mode = ie(_or(age < th.dwell, hold_r3), prev + 0.0 * mode, mode)
    if _sym(mode):
        return mode
    return int(np.asarray(mode)) if np.ndim(mode) == 0 else np.asarray(mode).astype(int)


def mode_name(mode_id: int) -> str:
    """Name ("T1".."R3") of a mode id 1..8."""
    return MODE_NAMES[int(mode_id) - 1]

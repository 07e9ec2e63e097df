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
T6    > 0    P_Lda > 0, T6 feasible Q1 = Qv2 - Qv3, Q2 = -Qv3         P1
====  =====  =====================  ================================  ============

T6 is not in the paper's table: a regenerative raise, the rod chamber's oil crossing to
the head through v3 (v1, v4, v5 shut), so the supply delivers (A1 - A2) x' instead of
A1 x'. Both chambers are then near P1 and the force is about P1 (A1 - A2), so it serves
the raises whose load the supply can lift on the smaller area. A raise with a positive
load picks, of T1 and T6, the feasible mode with the least expected supply power
(:func:`pvtool.control.regen.raise_choice`); with ``inputs.regen_enter`` never true
(the paper's controllers) the table is the paper's.

Regulation modes (``xd' = 0``), from the cylinder position error ``x - xd`` (m): R1 if
``x - xd > eps`` (valves as T3), R2 if ``x - xd < -eps`` (valves as T1), R3 otherwise
(all valves closed).

Every condition has a hysteresis band (:class:`ModeThresholds`); inside a band the
previous mode decides, so the previous mode is part of the controller state. Mode ids are
1..9 for T1..T6, R1..R3 (:data:`MODE_NAMES`). :func:`select_mode` works on floats (returns
an ``int``) and on CasADi SX (returns an SX expression); its inputs come as a
:class:`ModeInputs`.

Conditions are added to Table 2, each found necessary in closed-loop simulation:

* R3 (all valves shut) is entered only when the cylinder is at rest
  (``|x' qd| < v_rest``); shutting the valves on a moving boom stops it on the trapped
  oil and lets the expanding chamber cavitate.
* R1 and R2 have head flow in and out alike (the valve level's split range: R2's
  meter-in v2 and R1's outlets v3/v1 in both), so the swap between them, by the side of
  the error beyond ``eps_hi``, re-plans nothing. (With R1 outflow only and R2 inflow
  only, a swap on the sign of the flow the motion controller asked for was needed while
  the boom moved, and it made a relay: R1/R2 alternated every 17-25 ms after fast moves
  and for whole holds on off-model plants.)
* At rest within ``eps_stall`` after ``stall_time`` in R1/R2, R3 (an in-position window
  with a timeout), left beyond ``eps_stall`` plus the band's hysteresis.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from pvtool.model import ops

#: Mode names by id - 1: ids 1..6 are T1..T6, 7..9 are R1..R3.
MODE_NAMES = ("T1", "T2", "T3", "T4", "T5", "T6", "R1", "R2", "R3")

T1, T2, T3, T4, T5, T6, R1, R2, R3 = range(1, 10)
#: The tracking modes (the desired velocity is not zero); R1..R3 regulate.
TRACKING = (T1, T2, T3, T4, T5, T6)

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
        holds. 600 N (about 0.3 MPa on the head area), twice the load force the model
        can miss in friction alone on a rig whose friction differs from the model's
        (Coulomb 30 N m and 20 % of the viscous 80 N m s/rad at 1 rad/s, 46 N m, are
        190-320 N at the lever arms of 0.14-0.24 m): with 300 N the fast lowering
        without payload switched T3 <-> T5 up to six times on such plants, with 50 N
        the fast lowering with 25 kg, where P_Lda passes near zero during the 5 rad/s^2
        start, switched T3 -> T5 at full flow and the rod chamber cavitated.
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
    eps_stall, stall_time : float
        Position error (m) and time in R1/R2 (s): a boom at rest within ``eps_stall``
        after ``stall_time`` of regulation goes to R3. With deadband errors (a valve
        opening 0.1 V early passes about 1 L/min more than planned near its deadband,
        at the supply's drop) or friction, regulation near zero flow is a relay: it
        cycled for the whole final hold, 1.05 mrad off target with the boom at rest,
        circulating supply oil through the head and rod chambers (110-300 J in its last
        second). 4e-4 m is about 1.8 mrad of boom angle; 0.5 s several regulation
        periods. An in-position window with a timeout, as motion controllers have.
    a_rest : float
        Boom acceleration (rad/s^2, the controller's estimate) below which R3 may be
        entered. Shutting the valves while the pressures do not hold the boom still
        (it accelerates at a) lets it swing on the trapped oil by about a / wh^2 around
        the position they hold (wh ~ 40-55 rad/s, the trapped oil's frequency): with
        0.5 rad/s^2 about 0.3 mrad, inside the band; entered at a swing's turning point,
        R3 let the boom swing by 4-11 mrad on a soft, lightly damped plant.
    load_sign_robust : float
        Load sign from P_Lda (0, Table 1) or from the whole desired load force P_Ld (1).
    load_filter : float
        Time constant (s) of a first-order low-pass filter on that load force before its
        sign is taken. The sign says which chamber holds the load, a quasi-static
        property; P_Ld's robust part follows the velocity error at the motion loop's
        bandwidth (tens of rad/s), and unfiltered it flipped T1/T2 every 10-40 ms through
        a whole raise on a plant with 20 % less boom gravity. 50 ms: slower than that loop,
        fast against a load that changes over a move.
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
    regen_reserve, regen_band : float
        T6 (the regenerative raise, where the controller allows it) is feasible while the
        head pressure it needs stays ``regen_reserve`` below the highest supply pressure,
        and is entered ``regen_band`` further below (:mod:`pvtool.control.regen`).
        1 MPa: on the head-minus-rod area (0.96e-3 m^2 on the nominal rig) about 960 N
        of force for the feedback beyond the model's load, 1.6 times ``F_band``, and a
        drop at which v2 passes the fast raise's supply flow at half its opening.
        0.3 MPa of band: about 300 N, half ``F_band``, against a load the model's
        friction misses.
    regen_lookahead : float
        T6's feasibility is judged on the load ``regen_lookahead`` later where the load
        grows (the desired jerk through dP_Ld/dqdd_d): 0.1 s, half the fast move's
        acceleration phase, so that T6 is not entered at the start of an acceleration
        it cannot carry. Judged on P_Lda (the model's load for the desired motion), not
        on the filtered P_Ld the load sign uses: its robust part follows the velocity
        error, and on the corners of data/sweeps/corners.toml the slow raise with 25 kg
        then left and re-entered T6 up to 66 times. A least time in T1 before T6 is
        entered again (0.1-0.2 s) cut the fast raises' switches, but the slow raise with
        25 kg then reached 10.4-19.1 mrad on five of those corners; there is none.
    """

    v_on: float = field(default=2.0e-4, metadata={
        "unit": "m/s", "doc": "desired cylinder speed above which a move starts"})
    v_off: float = field(default=1.0e-4, metadata={
        "unit": "m/s", "doc": "desired cylinder speed below which a move ends"})
    F_band: float = field(default=600.0, metadata={
        "unit": "N", "doc": "half-width of the band around P_Lda = 0"})
    dP_band: float = field(default=5.0e4, metadata={
        "unit": "Pa", "doc": "half-width of the band around P1 = P2 (T3/T4)"})
    eps_lo: float = field(default=1.0e-4, metadata={
        "unit": "m", "doc": "position error below which regulation closes all valves (R3)"})
    eps_hi: float = field(default=2.0e-4, metadata={
        "unit": "m", "doc": "position error above which R3 opens again"})
    v_rest: float = field(default=1.0e-3, metadata={
        "unit": "m/s", "doc": "cylinder speed below which R3 may be entered"})
    a_rest: float = field(default=0.5, metadata={
        "unit": "rad/s^2", "doc": "boom acceleration below which R3 may be entered"})
    eps_stall: float = field(default=8.0e-4, metadata={
        "unit": "m", "doc": "position error within which regulation at rest gives up "
                            "after stall_time (R3)"})
    stall_time: float = field(default=0.5, metadata={
        "unit": "s", "doc": "time in R1/R2 after which regulation at rest within "
                            "eps_stall gives up (R3)"})
    load_sign_robust: float = field(default=1.0, metadata={
        "unit": "-", "doc": "load sign from P_Lda (0, Table 1) or the whole desired load "
                            "force P_Ld with its robust part (1)"})
    load_filter: float = field(default=0.05, metadata={
        "unit": "s", "doc": "time constant of the low-pass filter on the load force the "
                            "load sign is taken from (0: unfiltered)"})
    dwell: float = field(default=0.010, metadata={
        "unit": "s", "doc": "least time in a mode before another is chosen"})
    settle: float = field(default=0.2, metadata={
        "unit": "s", "doc": "least time in R3 before regulation opens the valves again"})
    regen_reserve: float = field(default=1.0e6, metadata={
        "unit": "Pa", "doc": "least drop kept between the head pressure T6 needs and the "
                             "supply limit"})
    regen_band: float = field(default=3.0e5, metadata={
        "unit": "Pa", "doc": "T6 is entered this far below its feasibility limit"})
    regen_lookahead: float = field(default=0.1, metadata={
        "unit": "s", "doc": "T6's feasibility is judged on the load this far ahead (the "
                            "desired jerk's part)"})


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
    age : time (s) the previous mode has been held (:attr:`ModeThresholds.dwell`,
        :attr:`ModeThresholds.settle`); the default, long ago, applies no dwell
    accel : the boom's estimated acceleration (rad/s^2); R3 is entered only when it is
        below ``a_rest`` too
    regen_enter, regen_stay : T6 may be entered, or kept, instead of T1 for a raise with
        a positive load (bool expressions, :func:`pvtool.control.regen.raise_choice`);
        never true for the paper's table
    drained : the off-side of regulation (the rod chamber) is near its set pressure;
        while it is not, regulation stays in R1/R2, which drain it, instead of shutting
        the valves in R3 (after T6 the rod chamber is at the head pressure); always true
        for the paper's table
    """

    xd_vel: Any
    P_Lda: Any
    P1: Any
    P2: Any
    x_err: Any
    x_vel: Any = 0.0
    age: Any = 1.0e9
    accel: Any = 0.0
    regen_enter: Any = False
    regen_stay: Any = False
    drained: Any = True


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
        Mode id 1..9 (:data:`MODE_NAMES`).
    """
    xd_vel, P_Lda, P1, P2 = inputs.xd_vel, inputs.P_Lda, inputs.P1, inputs.P2
    x_err, x_vel = inputs.x_err, inputs.x_vel
    prev = prev_mode
    prev_up = is_mode(prev, (T1, T2, T6))
    prev_down = is_mode(prev, (T3, T4, T5))
    up = _or(xd_vel > th.v_on, _and(prev_up, xd_vel > th.v_off))
    down = _and(_not(up), _or(xd_vel < -th.v_on, _and(prev_down, xd_vel < -th.v_off)))
    # Load sign: outside the band by P_Lda, inside it the previous tracking mode's sign.
    prev_pos = is_mode(prev, (T1, T3, T4, T6))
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
    # at rest: slow, and not accelerating (a boom swinging on its oil passes zero speed
    # at the swing's turning points)
    rest = _and(ops.fabs(x_vel) < th.v_rest, ops.fabs(inputs.accel) < th.a_rest)
    lo, hi = th.eps_lo, th.eps_hi
    ie = ops.if_else
    # from tracking inside the band while still moving, or with the off-side not yet
    # drained: brake the motion (R2 feeds the head side against a downward motion, R1
    # releases it against an upward one) or drain the off-side before R3
    band_moving = _and(_or(_not(rest), _not(inputs.drained)), ops.fabs(x_err) <= lo)
    r1_t = _or(x_err > lo, _and(band_moving, x_vel > 0))
    r2_t = _or(x_err < -lo, _and(band_moving, x_vel <= 0))
    # settled: at rest inside the band, or at rest inside the wider stall band after
    # regulating for stall_time (the valves cannot bring it closer without cycling)
    stalled = _and(is_mode(prev, (R1, R2)), inputs.age >= th.stall_time,
                   ops.fabs(x_err) <= th.eps_stall, ops.fabs(x_vel) < 5.0 * th.v_rest)
    settled = _and(_or(_and(rest, ops.fabs(x_err) <= lo), stalled), inputs.drained)
    # R3 is left beyond the stall band with the band's hysteresis: a boom parked by a
    # stall is not pulled back into the cycle it was stopped from
    out = th.eps_stall + (hi - lo)
    # R1 <-> R2: by the side of the error beyond eps_hi (Table 2 with hysteresis); both
    # have head flow in and out (the valve level's split range), so the swap re-plans
    # nothing and need not follow the flow asked for
    r2_r1 = _and(_not(settled), x_err < -hi)
    r1_r2 = _and(_not(settled), x_err > hi)
    r1_r1 = _and(_not(settled), _not(r2_r1))
    r2_r2 = _and(_not(settled), _not(r1_r2))
    r1 = ie(prev == R1, r1_r1, ie(prev == R2, r1_r2, ie(prev == R3, x_err > out, r1_t)))
    r2 = ie(prev == R1, r2_r1, ie(prev == R2, r2_r2, ie(prev == R3, x_err < -out, r2_t)))
    reg = ie(r1, R1 + 0.0 * x_err, ie(r2, R2 + 0.0 * x_err, R3 + 0.0 * x_err))
    down_mode = ie(pos, ie(p1_high, T3 + 0.0 * dP, T4 + 0.0 * dP), T5 + 0.0 * dP)
    # a raise with a positive load: T6 where it is feasible and cheaper (regen.py), with
    # its own hysteresis (entered below the limit's band, kept up to the limit)
    regen = _or(_and(prev == T6, inputs.regen_stay), _and(prev != T6, inputs.regen_enter))
    up_mode = ie(pos, ie(regen, T6 + 0.0 * dP, T1 + 0.0 * dP), T2 + 0.0 * dP)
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
    """Name ("T1".."R3") of a mode id 1..9."""
    return MODE_NAMES[int(mode_id) - 1]

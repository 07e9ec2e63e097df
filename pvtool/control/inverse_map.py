"""Pressure-compensated inverse valve mapping (DESIGN.md §3).

From the desired chamber flows of the active mode (``Q1M`` into the head chamber,
``Q2M`` out of the rod chamber, Eq. (4)) and the measured pressure drops, each used valve
gets ``x_i = K_i^-1(Qv_i / reg_sqrt(dP_i))`` through the *controller's own* copy of the
flow maps (a :class:`~pvtool.model.params.Rig` that may differ from the plant). A request
is clipped at 0 (a poppet cannot pass negative flow on command; a valve whose pressure
drop has the wrong sign is kept closed) and at full opening; ``clip`` is 1 when a bound
binds. Valves that the active mode does not use get 0 V; with ``v_ready > 0`` the
valves of the active configuration that have no request are held just below their
deadband (still shut) so that they open without the deadband's dead time.

Per mode (ids of :mod:`pvtool.control.modes`):

=========  ==========================================================================
T1, R2     Qv2 = Q1M (Ps -> P1), Qv5 = max(Q2M, 0) (P2 -> Pt), Qv4 = w max(-Q2M, 0)
T2         Qv3 = -Q2M (P2 -> P1 through the cross port), Qv2 = Q1M + Qv3
T3, R1     Qv3 = -Q1M (P1 -> P2), Qv5 = max(Q2M + Qv3, 0) (v3 serves the working side,
           v5 the rest), Qv4 = w max(-Q2M - Qv3, 0)
T4         Qv1 = -Q1M (P1 -> Pt), Qv4 = -Q2M (Ps -> P2)
T5         Qv1 = max(-Q1M, 0), Qv2 = w max(Q1M, 0), Qv4 = -Q2M
R3         all closed
=========  ==========================================================================

``Qv3`` in the T2 and T3 lines is the flow the controller's map predicts for the clipped
v3 command, so a saturated v3 is made up by v2 or v5.

Off-side make-up (an addition to Table 1): in T1/R2 the off-side P2 has only an outlet
(v5), in T3/R1 only the cross-port flow that the working side lets go, and in T5 the
off-side P1 only an outlet (v1). When the boom moves against the desired direction (an
overshoot at the end of a fast move with an unknown payload) the off-side chamber
expands, its regulator asks for inflow, and with the table's valves alone the pressure
would fall below tank pressure (cavitation). That inflow is then taken from the supply
through v4 (T1, R2, T3, R1) or v2 (T5), weighted by ``w`` (:func:`makeup_weight`): in
full once the off-side pressure is below ``P_full``, not at all above ``P_none``
(:class:`ValveAids`), so in
normal operation (off-side near P0 = 200 kPa) no make-up flows (on the nominal rig it
never does: the supply energy while lowering stays exactly zero).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.control.modes import R1, R2, T1, T2, T3, T4, T5, is_mode
from pvtool.model import ops
from pvtool.model.params import ConventionalValve, Rig, Valve
from pvtool.model.valves import (
    full_open_gain,
    inverse_flow_gain,
    reg_sqrt,
    valve_pressure_drops,
)

#: Smallest reg_sqrt(dP) (sqrt(Pa)) at which a valve is opened for flow; below it (a drop
#: of about 100 Pa with dPt = 1e4 Pa, or a drop of the wrong sign) the valve stays shut.
RS_MIN = 1.0
#: Flow requests (m^3/s) below -Q_TOL count as a binding clip at 0.
Q_TOL = 1.0e-9


@dataclass(frozen=True)
class FlowRequest:
    """One valve's request: the flow gain ``K`` (m^3/s/sqrt(Pa)) clipped to what the
    poppet can do, the flow ``Q`` (m^3/s) the model predicts for it, and ``clip`` (bool
    expression) when the request was clipped. The opening comes from ``K`` later, once
    per valve (:func:`command_for_gain`)."""

    K: Any
    Q: Any
    clip: Any


@dataclass(frozen=True)
class ValveOpening:
    """One valve's command ``v`` (V), the flow ``Q`` (m^3/s) the model predicts at that
    command, and ``clip`` (bool expression) when the request was clipped."""

    v: Any
    Q: Any
    clip: Any


def request_flow(Q_des: Any, dP: Any, valve: Valve | ConventionalValve, dPt: Any
                 ) -> FlowRequest:
    """Flow-gain request of one valve for the flow ``Q_des`` (m^3/s) at pressure drop
    ``dP`` (Pa): ``K = Q_des / reg_sqrt(dP)`` clipped to ``[0, K_full]``; zero when
    ``reg_sqrt(dP) <= RS_MIN``."""
    rs = reg_sqrt(dP, dPt)
    ok = rs > RS_MIN
    K_raw = Q_des / ops.fmax(rs, RS_MIN)
    K_full = full_open_gain(valve)
    K = ops.if_else(ok, ops.clip(K_raw, 0.0, K_full), 0.0 * K_raw)
    clip = ops.if_else(Q_des < -Q_TOL, 1.0, 0.0) + ops.if_else(ok, 0.0, 1.0) * ops.if_else(
        Q_des > Q_TOL, 1.0, 0.0) + ops.if_else(ok, 1.0, 0.0) * ops.if_else(K_raw > K_full,
                                                                         1.0, 0.0)
    return FlowRequest(K, K * rs, clip > 0.5)


def command_for_gain(K: Any, valve: Valve | ConventionalValve) -> Any:
    """Command (V) that opens ``valve`` to the flow gain ``K``: K^-1, at most v_max."""
    return ops.fmin(inverse_flow_gain(K, valve), valve.v_max)


def open_for_flow(Q_des: Any, dP: Any, valve: Valve | ConventionalValve, dPt: Any) -> ValveOpening:
    """Command (V) of one valve for the flow ``Q_des`` (m^3/s) at pressure drop ``dP`` (Pa):
    :func:`request_flow`, then :func:`command_for_gain`."""
    r = request_flow(Q_des, dP, valve, dPt)
    return ValveOpening(command_for_gain(r.K, valve), r.Q, r.clip)


@dataclass(frozen=True)
class ValveCommands:
    """Commands v1..v5 (V), model flows Qv1..Qv5 (m^3/s) and the clip flag (0 or 1)."""

    v: tuple[Any, ...]
    Qv: tuple[Any, ...]
    clip: Any


def makeup_weight(P: Any, P_full: Any, P_none: Any) -> Any:
    """Share (0..1) of an off-side inflow request served by make-up at pressure ``P``:
    1 at or below ``P_full``, 0 at or above ``P_none`` (Pa), linear in between."""
    return ops.clip((P_none - P) / (P_none - P_full), 0.0, 1.0)


def _with_unserved(r: FlowRequest, Q_neg: Any, w: Any) -> FlowRequest:
    """``r`` with its clip flag also raised when an inflow request ``Q_neg`` is left
    (mostly) unserved, i.e. the make-up weight ``w`` is below one half."""
    return FlowRequest(r.K, r.Q, ops.if_else(r.clip, 1.0, 0.0) + ops.if_else(
        Q_neg > Q_TOL, 1.0, 0.0) * ops.if_else(w < 0.5, 1.0, 0.0) > 0.5)


@dataclass(frozen=True)
class ValveAids:
    """Valve-level additions of the programmable valve's inverse mapping (SI).

    Parameters
    ----------
    P_full, P_none : float or SX
        The off-side make-up serves an inflow request in full when the off-side pressure
        is at or below ``P_full`` (Pa) and not at all from ``P_none`` (Pa) up
        (:func:`makeup_weight`), so it acts only against cavitation.
    v_ready : float or SX
        If > 0, a valve of the active configuration whose request is zero is held
        ``v_ready`` (V) below its deadband (still shut) instead of at 0 V, so that it
        opens without first travelling through the deadband.
    """

    P_full: Any = 5.0e4
    P_none: Any = 1.5e5
    v_ready: Any = 0.0


def programmable_commands(mode: Any, Q1M: Any, Q2M: Any, P1: Any, P2: Any, model: Rig,
                          aids: ValveAids | None = None) -> ValveCommands:
    """Valve commands of the programmable valve for the mode id ``mode`` (see module
    docstring).

    Every configuration's requests are formed, the active one's are picked per valve,
    and each valve's table is inverted once.

    Parameters
    ----------
    mode : mode id 1..8 (:mod:`pvtool.control.modes`)
    Q1M, Q2M : desired flows into the head and out of the rod chamber (m^3/s)
    P1, P2 : measured chamber pressures (Pa); supply and tank pressures from ``model``
    model : the controller's rig (flow maps, supply)
    aids : make-up band and ready offset (:class:`ValveAids`; default: its defaults)

    Returns
    -------
    ValveCommands
        v1..v5 (V), the model flows (m^3/s) and the clip flag.
    """
    aids = aids or ValveAids()
    P_full, P_none, v_ready = aids.P_full, aids.P_none, aids.v_ready
    V, dPt = model.valves, model.dPt
    d = valve_pressure_drops(P1, P2, model.supply.Ps, model.supply.Pt)
    zero = 0.0 * (Q1M + Q2M)
    closed = FlowRequest(zero, zero, zero > 1.0)

    w1 = makeup_weight(P1, P_full, P_none)
    w2 = makeup_weight(P2, P_full, P_none)
    # Each configuration: (request, used) per valve; "used" valves are held ready.
    # T1 / R2 (off-side make-up through v4 when the P2 regulator asks for inflow)
    a2 = request_flow(Q1M, d[1], V[1], dPt)
    a4 = request_flow(w2 * ops.fmax(-Q2M, 0.0), d[3], V[3], dPt)
    a5 = _with_unserved(request_flow(ops.fmax(Q2M, 0.0), d[4], V[4], dPt), -Q2M, w2)
    cfg_a = ((closed, False), (a2, True), (closed, False), (a4, True), (a5, True))
    # T2: reverse cross-port flow Q2M from P2 to P1, the supply tops up the head side
    b3 = request_flow(Q2M, -d[2], V[2], dPt)
    b3 = FlowRequest(b3.K, -b3.Q, b3.clip)
    b2 = request_flow(Q1M + b3.Q, d[1], V[1], dPt)
    cfg_b = ((closed, False), (b2, True), (b3, True), (closed, False), (closed, False))
    # T3 / R1: regeneration P1 -> P2, the rest of the head flow to tank through v5
    c3 = request_flow(-Q1M, d[2], V[2], dPt)
    c5 = _with_unserved(request_flow(ops.fmax(Q2M + c3.Q, 0.0), d[4], V[4], dPt),
                        -Q2M - c3.Q, w2)
    c4 = request_flow(w2 * ops.fmax(-Q2M - c3.Q, 0.0), d[3], V[3], dPt)
    cfg_c = ((closed, False), (closed, False), (c3, True), (c4, True), (c5, True))
    # T4
    e1 = request_flow(-Q1M, d[0], V[0], dPt)
    e4 = request_flow(-Q2M, d[3], V[3], dPt)
    cfg_e = ((e1, True), (closed, False), (closed, False), (e4, True), (closed, False))
    # T5 (off-side make-up through v2 when the P1 regulator asks for inflow)
    f1 = _with_unserved(request_flow(ops.fmax(-Q1M, 0.0), d[0], V[0], dPt), Q1M, w1)
    f2 = request_flow(w1 * ops.fmax(Q1M, 0.0), d[1], V[1], dPt)
    cfg_f = ((f1, True), (f2, True), (closed, False), (e4, True), (closed, False))
    configs = (cfg_a, cfg_b, cfg_c, cfg_e, cfg_f)
    active = (is_mode(mode, (T1, R2)), mode == T2, is_mode(mode, (T3, R1)), mode == T4,
              mode == T5)
    ie = ops.if_else

    def pick(values: list[Any]) -> Any:
        out = zero
        for flag, val in zip(reversed(active), reversed(values), strict=True):
            out = ie(flag, val, out)
        return out

    v, Qv, clip = [], [], zero
    ready_on = v_ready > 0.0
    for i in range(5):
        K = pick([c[i][0].K for c in configs])
        Qv.append(pick([c[i][0].Q for c in configs]))
        clip = clip + pick([ie(c[i][0].clip, 1.0, 0.0) + zero for c in configs])
        used = pick([zero + (1.0 if c[i][1] else 0.0) for c in configs])
        vi = command_for_gain(K, V[i])
        v.append(ie(ready_on * (used > 0.5), ops.fmax(vi, V[i].deadband - v_ready), vi))
    return ValveCommands(tuple(v), tuple(Qv), ops.fmin(clip, 1.0))


@dataclass(frozen=True)
class SpoolCommand:
    """Conventional valve: spool command ``u`` (V, > 0 extends), the linked model flows
    ``Q1`` into the head and ``Q2`` out of the rod chamber (m^3/s), ``extend`` (bool
    expression) and ``clip`` (0 or 1)."""

    u: Any
    Q1: Any
    Q2: Any
    extend: Any
    clip: Any


def conventional_command(N: Any, c1: Any, c2: Any, P1: Any, P2: Any, model: Rig) -> SpoolCommand:
    """Spool command of the four-way valve for the net flow demand ``N = c1 Q1 + c2 Q2``.

    With linked orifices ``Q1 = K rs1``, ``Q2 = K rs2`` (extend: rs1 = reg_sqrt(Ps - P1),
    rs2 = reg_sqrt(P2 - Pt); retract: Q1 = -K reg_sqrt(P1 - Pt), Q2 = -K reg_sqrt(Ps - P2)),
    so ``K = |N| / (c1 rs1 + c2 rs2)``: the head-side flow that the ARC asks for,
    ``Q1M = K rs1``, with the rod-side flow it brings along. The direction is the sign of
    ``N``; ``K`` is clipped to [0, K_full] and inverted through the conventional table.

    Parameters
    ----------
    N : net flow demand (m^2/s); c1 = A1/V1, c2 = A2/V2 (1/m); P1, P2 measured (Pa)
    """
    cv, dPt = model.conventional, model.dPt
    Ps, Pt = model.supply.Ps, model.supply.Pt
    rs1p, rs2p = reg_sqrt(Ps - P1, dPt), reg_sqrt(P2 - Pt, dPt)
    rs1n, rs2n = reg_sqrt(P1 - Pt, dPt), reg_sqrt(Ps - P2, dPt)
    extend = N > 0
    g = ops.if_else(extend, c1 * rs1p + c2 * rs2p, c1 * rs1n + c2 * rs2n)
    g_min = RS_MIN * (c1 + c2)
    ok = g > g_min
    K_raw = ops.fabs(N) / ops.fmax(g, g_min)
    K_full = full_open_gain(cv)
    K = ops.if_else(ok, ops.clip(K_raw, 0.0, K_full), 0.0 * K_raw)
    mag = ops.fmin(inverse_flow_gain(K, cv), cv.v_max)
    u = ops.if_else(extend, mag, -mag)
    Q1 = ops.if_else(extend, K * rs1p, -K * rs1n)
    Q2 = ops.if_else(extend, K * rs2p, -K * rs2n)
    wanted = ops.if_else(ops.fabs(N) > Q_TOL * (c1 + c2), 1.0, 0.0)
    clip = ops.if_else(ok, ops.if_else(K_raw > K_full, 1.0, 0.0), wanted) + 0.0 * N
    return SpoolCommand(u, Q1, Q2, extend, clip)

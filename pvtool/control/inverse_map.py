"""Pressure-compensated inverse valve mapping (docs/control.md, "Valve level").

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
T1, R2     Qv2 = Q1M (Ps -> P1), Qv5 = max(Q2M, 0) (P2 -> Pt)
T2         Qv3 = -Q2M (P2 -> P1 through the cross port), Qv2 = Q1M + Qv3_est, and
           Qv1 = -(Q1M + Qv3_est) (P1 -> Pt) when the off-side head must let oil out
T3, R1     Qv3 = -Q1M (P1 -> P2), Qv5 = max(Q2M + Qv3_est, 0) (v3 serves the working
           side, v5 the rest); beyond what v3 can pass, v1 (P1 -> Pt) takes the rest
T4         Qv1 = -Q1M (P1 -> Pt), Qv4 = -Q2M (Ps -> P2)
T5         Qv1 = max(-Q1M, 0), Qv4 = -Q2M
T6         Qv3 = -min(Q2M, max(Q1M, 0)) (P2 -> P1 through the cross port), Qv2 = Q1M +
           Qv3_est (the supply tops up the head); v1, v4, v5 shut
R3         all closed
=========  ==========================================================================

**Drops at the regulated off-side.** A valve on a path of the off-side chamber is
inverted at the drop it has once that chamber is at its set pressure P0 (the regulator's
job), not at the measured one; the working side's valves at the measured drops. At the
measured drop an off-side outlet would be a flow source: the poppet, moved through its
lag, would cancel the orifice's own pressure feedback (at a fixed opening the flow grows
as sqrt(P - Pt), which pulls the chamber back to P0 within about C / (dQ/dP), a few ms)
and leave only the regulator. Worse, the rod chamber's balance in T3 fed back on
itself: a rod pressure above P0 shrinks the measured cross-port drop P1 - P2, so the
cross-port flow estimated at it, and with it v5's drain, fell, and the rod pressure rose
further (2.3 MPa over P0 on a plant with v3's flow gain 15 % low). Planned at P0, the
paths are: T1/R2's v5 and T3/R1's v5 at P0 - Pt, T3/R1's cross port at P1 - P0; T2's
v1 at P0 - Pt, its cross port at P2 - P0 and its supply top-up v2 at Ps - P0; T5's v1 at
P0 - Pt. T6's cross port is planned at its set drop ``dP_regen`` (the rod chamber held
that far above the head), while the rod chamber lets oil out; while it is still below
the head (just after a switch from T1, the rod at P0) v3 fills it from the head at the
measured drop.

``Qv3_est`` is the cross-port flow at the valve's *estimated* opening (the controller's
copy of the valve dynamics, :mod:`pvtool.control.valve_observer`), not at its command:
the valve lags its command by about 2 zeta / omega_v = 6 ms, and the split valve (v2 in
T2, v5 in T3) must pass what v3 really passes now.

T3 overflow: in T3/R1 the head chamber empties through v3, whose capacity
K3_full reg_sqrt(P1 - P0) falls with P1 (at the start of a fast lowering it is too
small). The part of the request beyond that capacity goes to tank through v1 (still no
supply flow), so the split is continuous in the request: v1 opens from zero as the
request passes v3's capacity. (A switched split, v3 forced fully open and v1 given the
difference to v3's *lagging* flow, overshot: both valves arrived fully open together,
the head pressure collapsed, the split switched back, a 14 Hz cycle of v1 between shut
and 10 V on slower valves.) ``boost`` is 1 while v1 takes an overflow (logged only).

The off-side chamber of T1/R2 has only an outlet (v5), of T5 only v1: an inflow request
there (the regulator asking for Q2M < 0 or Q1M > 0) is not served by the valve (it is
flagged in ``clip``); the rig's anti-cavitation check valves from tank fill a chamber
that falls below tank pressure.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from pvtool.control.modes import R1, R2, T1, T2, T3, T4, T5, T6, is_mode
from pvtool.control.valve_observer import ValveStep, predicted_opening
from pvtool.model import ops
from pvtool.model.params import ConventionalValve, Rig, Supply, Valve
from pvtool.model.valves import (
    SUPPLY_VALVES,
    flow_gain,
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


def _with_unserved(r: FlowRequest, Q_neg: Any) -> FlowRequest:
    """``r`` with its clip flag also raised when an inflow request ``Q_neg`` > 0 (one
    the configuration has no valve for) is left unserved."""
    return FlowRequest(r.K, r.Q, ops.if_else(r.clip, 1.0, 0.0) + ops.if_else(
        Q_neg > Q_TOL, 1.0, 0.0) > 0.5)


@dataclass(frozen=True)
class ValveLevel:
    """Valve-level inputs of the programmable valve's inverse mapping.

    Parameters
    ----------
    x_est, xd_est : tuple of 5 (float or SX)
        Estimated openings (V) and opening rates (V/s) of v1..v5, from the controller's
        copy of the valve dynamics (:mod:`pvtool.control.valve_observer`).
    horizon : float or SX
        How far ahead (s) the requests aim (the lead): the split valve is set for the
        cross-port flow v3 will pass then, predicted from its state and new command.
    dP3_rate : float or SX
        Rate (Pa/s) of the cross-port drop planned in T3/R1, P1 - P0, that the
        controller's model predicts (dP1/dt of Eq. (3) with the flows at the estimated
        openings): the cross-port flow is predicted at the drop ``horizon`` ahead too.
    v_ready : float or SX
        If > 0, a valve of the active configuration whose request is zero is held
        ``v_ready`` (V) below its deadband (still shut) instead of at 0 V, so that it
        opens without first travelling through the deadband.
    ahead : ValveStep or None
        The valve dynamics over ``horizon`` as a linear map (computed once per run);
        None: integrated here (:func:`~pvtool.control.valve_observer.predicted_opening`).
    P0 : float or SX
        The off-side set pressure (Pa): the off-side paths are planned at it.
    dP_regen : float or SX
        The cross port's set drop in T6 (Pa, rod chamber above the head).
    regen : bool
        Whether T6's configuration is formed: only for the controllers whose mode table
        has T6, so that the others' generated code carries none of it (structure, not a
        number).
    """

    x_est: tuple[Any, ...] = (0.0,) * 5
    xd_est: tuple[Any, ...] = (0.0,) * 5
    horizon: Any = 0.0
    dP3_rate: Any = 0.0
    v_ready: Any = 0.0
    ahead: ValveStep | None = None
    P0: Any = 2.0e5
    dP_regen: Any = 1.0e5
    regen: bool = False


@dataclass(frozen=True)
class ValveCommands:
    """Commands v1..v5 (V), model flows Qv1..Qv5 (m^3/s), the clip flag (0 or 1) and the
    T3 overflow flag ``boost`` (1 while v1 takes what v3 cannot pass, else 0)."""

    v: tuple[Any, ...]
    Qv: tuple[Any, ...]
    clip: Any
    boost: Any


#: Share of v5's full-open flow the T3 split keeps in reserve: the cross port is given
#: no more than the rod chamber's need plus what v5 can drain with this reserve, so that
#: v5 keeps authority over the off-side pressure with a flow gain 15 % below the model's.
DRAIN_RESERVE = 0.15


@dataclass(frozen=True)
class CrossPortSplit:
    """T3/R1: the head outflow ``-Q1M`` split between the cross port (``Q3``, m^3/s,
    P1 -> P2) and v1 to tank (``Q1``, m^3/s, the rest)."""

    Q3: Any
    Q1: Any


def t3_split(Q1M: Any, Q2M: Any, r: tuple[Any, ...], model: Rig) -> CrossPortSplit:
    """Split of the head outflow in T3/R1 (docs/control.md, "Valve level").

    The cross port carries ``Q3 = min(H, cap3, max(R, 0) + (1 - DRAIN_RESERVE) cap5)``
    with ``H = -Q1M`` the head outflow, ``R = -Q2M`` the rod chamber's inflow need, cap3
    and cap5 the full-open flows of v3 and v5 at the drops ``r`` (Pa, v1..v5) planned
    with the rod chamber at its set pressure (P1 - P0 and P0 - Pt); v1 takes ``H - Q3``.
    It is continuous in the requests, so v1 opens from zero as the request passes what
    regeneration can take.
    """
    V, dPt = model.valves, model.dPt
    H = ops.fmax(-Q1M, 0.0)
    cap3 = full_open_gain(V[2]) * ops.fmax(reg_sqrt(r[2], dPt), 0.0)
    cap5 = full_open_gain(V[4]) * ops.fmax(reg_sqrt(r[4], dPt), 0.0)
    Q3 = ops.fmin(ops.fmin(H, cap3), ops.fmax(-Q2M, 0.0) + (1.0 - DRAIN_RESERVE) * cap5)
    return CrossPortSplit(Q3, H - Q3)


def predicted_drop(dP: Any, rate: Any, horizon: Any) -> Any:
    """Pressure drop (Pa) ``horizon`` (s) ahead from the drop ``dP`` and its rate
    (Pa/s): linear while it grows, exponential while a positive drop falls (the drop
    across an open orifice between two compliant chambers relaxes towards zero; a
    linear extrapolation would cross zero and plan a reversed flow)."""
    falling = ops.if_else(dP > 0.0, ops.if_else(rate < 0.0, 1.0, 0.0), 0.0)
    decay = dP * ops.exp(ops.fmin(horizon * rate / ops.fmax(dP, 1.0), 0.0))
    return ops.if_else(falling > 0.5, decay, dP + horizon * rate)


def _cross_port_flow(K3: Any, rs3: Any, level: ValveLevel, model: Rig) -> Any:
    """Cross-port flow Qv3 (m^3/s, P1 -> P2 positive) at the opening v3 reaches
    ``level.horizon`` ahead with the command for the gain ``K3``."""
    v3 = command_for_gain(K3, model.valves[2])
    if level.ahead is not None:
        x3 = level.ahead.apply(level.x_est[2], level.xd_est[2], v3)[0]
    else:
        x3 = predicted_opening(level.x_est[2], level.xd_est[2], v3, model.valve_dynamics,
                               level.horizon)
    return flow_gain(x3, model.valves[2]) * rs3


def _regen_drop(Q2M: Any, d: OffsideDrops, level: ValveLevel) -> Any:
    """T6's cross-port drop P1 - P2 (Pa) to plan with: minus the set drop while the rod
    chamber lets oil out into the head (``Q2M >= 0``), the measured drop while it is to
    be filled from the head (module docstring)."""
    return ops.if_else(Q2M >= 0.0, -level.dP_regen, ops.fmax(d.measured[2], level.dP_regen))


def _regen_cross_port(Q1M: Any, Q2M: Any, d: OffsideDrops, model: Rig,
                      level: ValveLevel) -> tuple[FlowRequest, Any]:
    """T6's cross-port request and its signed reg_sqrt of the planned drop (P1 -> P2
    positive): the rod chamber's outflow Q2M into the head at the set drop, at most the
    head inflow Q1M asked for (where the head is to take less than the rod gives, v3
    throttles: the rising boom compresses the rod chamber and the force falls, the only
    way T6 has to brake); while the rod is below the head, its inflow from the head at
    the measured drop."""
    dP6 = _regen_drop(Q2M, d, level)
    Q6 = ops.if_else(Q2M >= 0.0, ops.fmin(Q2M, ops.fmax(Q1M, 0.0)), -Q2M)
    g3 = request_flow(Q6, ops.fabs(dP6), model.valves[2], model.dPt)
    return (FlowRequest(g3.K, ops.if_else(Q2M >= 0.0, -g3.Q, g3.Q), g3.clip),
            reg_sqrt(dP6, model.dPt))


def _configurations(Q1M: Any, Q2M: Any, d: OffsideDrops, model: Rig, level: ValveLevel,
                    split: CrossPortSplit, mode: Any) -> tuple:
    """Per configuration (T1, T2, T3, T4, T5, R1/R2 and, with ``level.regen``, T6) the
    pair (whether it is active, the (request, used) of v1..v5); ``d`` the measured and
    regulated drops, ``mode`` the active mode id."""
    V, dPt = model.valves, model.dPt
    m, rod, head = d.measured, d.rod_at_P0, d.head_at_P0
    t2 = mode == T2
    # the cross port's signed drop: P2 - P0 reversed in T2, P1 - P0 a lag ahead in T3/R1
    rs3 = ops.if_else(t2, reg_sqrt(head[2], dPt),
                      reg_sqrt(predicted_drop(rod[2], level.dP3_rate, level.horizon), dPt))
    zero = 0.0 * (Q1M + Q2M)
    closed = FlowRequest(zero, zero, zero > 1.0)
    # T1 / R2: meter-in v2, meter-out v5 (no inflow path into the rod chamber)
    a2 = request_flow(Q1M, m[1], V[1], dPt)
    a5 = _with_unserved(request_flow(ops.fmax(Q2M, 0.0), rod[4], V[4], dPt), -Q2M)
    cfg_a = ((closed, False), (a2, True), (closed, False), (closed, False), (a5, True))
    # T2: reverse cross-port flow Q2M from P2 to P1, the supply tops up the head side
    b3 = request_flow(Q2M, -head[2], V[2], dPt)
    b3 = FlowRequest(b3.K, -b3.Q, b3.clip)
    # T3 / R1: regeneration P1 -> P2 as far as v3 and v5 can take it (t3_split), the rest
    # of the head outflow to tank through v1, the rod chamber's excess through v5
    c3 = request_flow(split.Q3, rod[2], V[2], dPt)
    K3 = ops.if_else(t2, b3.K, c3.K)
    if level.regen:  # T6 (the controllers whose table has it)
        g3, rs6 = _regen_cross_port(Q1M, Q2M, d, model, level)
        t6 = mode == T6
        K3, rs3 = ops.if_else(t6, g3.K, K3), ops.if_else(t6, rs6, rs3)
    # what v3 passes at the active configuration's gain: T2, T6 and T3/R1 are never
    # active together, so one prediction serves all (the others are not picked)
    Qv3_est = _cross_port_flow(K3, rs3, level, model)
    b2 = request_flow(Q1M + Qv3_est, head[1], V[1], dPt)
    # the off-side head chamber's outlet: v1 drains what the regulator asks out of it
    # (at the switch from T1 the head is still at the raise's pressure)
    b1 = request_flow(ops.fmax(-Q1M - Qv3_est, 0.0), head[0], V[0], dPt)
    cfg_b = ((b1, True), (b2, True), (b3, True), (closed, False), (closed, False))
    c1 = request_flow(split.Q1, m[0], V[0], dPt)
    c5 = _with_unserved(request_flow(ops.fmax(Q2M + Qv3_est, 0.0), rod[4], V[4], dPt),
                        -Q2M - Qv3_est)
    cfg_c = ((c1, True), (closed, False), (c3, True), (closed, False), (c5, True))
    # R1 / R2: T3's outflow path and T1's meter-in together (split range on the sign of
    # Q1M), so regulation has head flow in both directions without a mode switch
    r2 = request_flow(ops.fmax(Q1M, 0.0), m[1], V[1], dPt)
    cfg_r = ((c1, True), (r2, True), (c3, True), (closed, False), (c5, True))
    # T4
    e1 = request_flow(-Q1M, m[0], V[0], dPt)
    e4 = request_flow(-Q2M, m[3], V[3], dPt)
    cfg_e = ((e1, True), (closed, False), (closed, False), (e4, True), (closed, False))
    # T5 (no inflow path into the head chamber)
    f1 = _with_unserved(request_flow(ops.fmax(-Q1M, 0.0), head[0], V[0], dPt), Q1M)
    cfg_f = ((f1, True), (closed, False), (closed, False), (e4, True), (closed, False))
    out = [(mode == T1, cfg_a), (t2, cfg_b), (mode == T3, cfg_c), (mode == T4, cfg_e),
           (mode == T5, cfg_f), (is_mode(mode, (R1, R2)), cfg_r)]
    if level.regen:
        g2 = request_flow(Q1M + Qv3_est, m[1], V[1], dPt)
        out.append((t6, ((closed, False), (g2, True), (g3, True), (closed, False),
                         (closed, False))))
    return tuple(out)


def with_supply_pressure(model: Rig, Ps: Any) -> Rig:
    """The controller's model with the measured supply pressure ``Ps`` (Pa) in place of
    its nominal one: the inverse maps meter against what the pump delivers now."""
    return replace(model, supply=replace(model.supply, Ps=Ps))


def planned_drops(P1: Any, P2: Any, supply: Supply, ls: Any) -> tuple[Any, ...]:
    """Pressure drops (Pa) across v1..v5 with the chamber pressures ``P1``, ``P2`` and the
    supply pressure ``supply.Ps``.

    With a load-sensing pump (``ls = 1``) the supply valves' drops (v2, v4) are at least
    the margin: the pump rises to the fed chamber's pressure plus the margin once the
    valve opens (and stays at standby until it does, so the measured drop alone would
    never open it). The pump's lag is not modelled here; it shows in the tracking error.
    A constant supply (``ls = 0``) plans with the drops as they are, those of the supply
    valves floored at 0 (a reversed drop plans no flow; the plant's orifice law does let
    it reverse, only the load-sensing pump line has a check valve).
    """
    d = valve_pressure_drops(P1, P2, supply.Ps, supply.Pt)
    floor = ls * supply.margin
    return tuple(ops.fmax(dp, floor) if i in SUPPLY_VALVES else dp for i, dp in enumerate(d))


@dataclass(frozen=True)
class OffsideDrops:
    """The drops (Pa, v1..v5) the valve level plans with: ``measured`` at the measured
    chamber pressures, ``rod_at_P0`` with the rod chamber at the off-side set pressure
    (the off-side of T1, T3, R1, R2), ``head_at_P0`` with the head chamber at it (T2,
    T5). See the module docstring, "Drops at the regulated off-side"."""

    measured: tuple[Any, ...]
    rod_at_P0: tuple[Any, ...]
    head_at_P0: tuple[Any, ...]


def offside_drops(P1: Any, P2: Any, P0: Any, supply: Supply, ls: Any) -> OffsideDrops:
    """:class:`OffsideDrops` for the measured ``P1``, ``P2`` and the set pressure ``P0``
    (Pa), each by :func:`planned_drops`."""
    return OffsideDrops(planned_drops(P1, P2, supply, ls), planned_drops(P1, P0, supply, ls),
                        planned_drops(P0, P2, supply, ls))


def programmable_commands(mode: Any, Q1M: Any, Q2M: Any, P1: Any, P2: Any, model: Rig,
                          level: ValveLevel | None = None, ls: Any = 0.0) -> ValveCommands:
    """Valve commands of the programmable valve for the mode id ``mode`` (see module
    docstring).

    Every configuration's requests are formed, the active one's are picked per valve,
    and each valve's table is inverted once.

    Parameters
    ----------
    mode : mode id 1..9 (:mod:`pvtool.control.modes`)
    Q1M, Q2M : desired flows into the head and out of the rod chamber (m^3/s)
    P1, P2 : measured chamber pressures (Pa); supply and tank pressures from ``model``
    model : the controller's rig (flow maps, supply; :func:`with_supply_pressure`)
    level : estimated openings, ready offset (:class:`ValveLevel`)
    ls : 1 for a load-sensing pump, 0 for a constant supply (:func:`planned_drops`)

    Returns
    -------
    ValveCommands
        v1..v5 (V), the model flows (m^3/s), the clip flag and the T3 overflow flag.
    """
    level = level or ValveLevel()
    V = model.valves
    d = offside_drops(P1, P2, level.P0, model.supply, ls)
    split = t3_split(Q1M, Q2M, d.rod_at_P0, model)
    active, configs = zip(*_configurations(Q1M, Q2M, d, model, level, split, mode),
                          strict=True)
    ie = ops.if_else
    zero = 0.0 * (Q1M + Q2M)

    def pick(values: list[Any]) -> Any:
        out = zero
        for flag, val in zip(reversed(active), reversed(values), strict=True):
            out = ie(flag, val, out)
        return out

    v, Qv, clip = [], [], zero
    ready_on = level.v_ready > 0.0
    for i in range(5):
        K = pick([c[i][0].K for c in configs])
        Qv.append(pick([c[i][0].Q for c in configs]))
        clip = clip + pick([ie(c[i][0].clip, 1.0, 0.0) + zero for c in configs])
        used = pick([zero + (1.0 if c[i][1] else 0.0) for c in configs])
        vi = command_for_gain(K, V[i])
        v.append(ie(ready_on * (used > 0.5), ops.fmax(vi, V[i].deadband - level.v_ready),
                    vi))
    boost = ops.if_else(is_mode(mode, (T3, R1)), ops.if_else(split.Q1 > Q_TOL, 1.0, 0.0),
                        0.0) + zero
    return ValveCommands(tuple(v), tuple(Qv), ops.fmin(clip, 1.0), boost)

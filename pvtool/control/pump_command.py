"""Electronic load sensing: the pressure command an ARC controller sends a load-sensing
pump (docs/energy.md, "Supply models").

The pump follows its reference with the lag ``tau_p`` (:mod:`pvtool.model.supply`), so
the controller commands the pressure the move will need one lag ahead:

1. the desired motion ``T = lead tau_p`` ahead, extrapolated from ``q_d .. qddd_d`` (the
   trajectory's jerk is piecewise constant, so within a segment this is exact),
   :func:`motion_ahead`;
2. the load force the controller's adapted model needs for that motion, Step 1 of the
   ARC with the current estimates th1..th6 on the desired motion (z1 = z2 = 0),
   :func:`load_force_ahead`, plus the robust part of the desired load force now
   (P_Ld - P_Lda, the feedback on the velocity error): what the adapted model does not
   know yet (an unknown payload before th1 has converged) shows there first;
3. the chamber the supply feeds in the chosen mode, at the pressure that gives that
   force with the off-side at the regulator's set pressure P0, and the flow into it,
   :func:`programmable_feeds` (one entry per mode id of :mod:`pvtool.control.modes`);
4. plus the drop across the fully open meter-in valve at that flow
   (:func:`meter_in_drop`) and the margin: :func:`feed_pressure`.

The four-way valve of the baseline has its own required pressure
(:func:`four_way_pressure`): its meter-in and meter-out orifices are linked by the port
ratio, so the meter-out drop is tied to the meter-in drop by the flow ratio of the
cylinder.

Every function takes floats or CasADi symbols (:mod:`pvtool.model.ops`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.control.arc import Desired, Measured, Step1, step1
from pvtool.control.modes import R1, R2, R3, T1, T2, T3, T4, T5, T6
from pvtool.control.regen import head_pressures
from pvtool.control.settings import ArcParams
from pvtool.model import ops
from pvtool.model.kinematics import lever_arm
from pvtool.model.params import Rig
from pvtool.model.valves import full_open_gain


@dataclass(frozen=True)
class Ahead:
    """The desired motion a pump lag ahead as the command law uses it: the lever arm
    ``xp`` = x'(q) (m/rad) and the desired velocity ``qd`` (rad/s) there, the load force
    ``F`` (N) the adapted model needs for it, the off-side set pressure ``P0`` (Pa) and
    the cross port's set drop in the regenerative raise T6, ``dP_regen`` (Pa)."""

    xp: Any
    qd: Any
    F: Any
    P0: Any
    dP_regen: Any = 1.0e5


@dataclass(frozen=True)
class Feed:
    """What the supply feeds in one mode: the fed chamber's pressure ``P`` (Pa), the
    flow ``Q`` into it (m^3/s, at least 0) and the full-open flow gain ``K`` of its
    meter-in path (m^3/s/sqrt(Pa))."""

    P: Any
    Q: Any
    K: Any


@dataclass(frozen=True)
class PumpCommand:
    """The pump pressure command ``P_cmd`` (Pa, 0: none), the load force it plans for a
    lag ahead ``F`` (N, :func:`ahead_of`) and the pump pressure the law asks for,
    ``P_need`` (Pa; the command on a load-sensing supply)."""

    P_cmd: Any
    F: Any
    P_need: Any


def motion_ahead(d: Desired, T: Any) -> Desired:
    """The desired motion ``T`` (s) ahead of ``d``, by its Taylor polynomial with the jerk
    ``qddd_d`` held: angle (rad), velocity (rad/s), acceleration (rad/s^2), jerk
    (rad/s^3)."""
    q = d.q_d + T * (d.qd_d + T * (d.qdd_d / 2.0 + T * d.qddd_d / 6.0))
    qd = d.qd_d + T * (d.qdd_d + T * d.qddd_d / 2.0)
    return Desired(q, qd, d.qdd_d + T * d.qddd_d, d.qddd_d)


def load_force_ahead(a: Desired, th: Any, model: Rig, P: ArcParams) -> Any:
    """Load force P1 A1 - P2 A2 (N) the controller's adapted model needs to move along
    the desired motion ``a``: the ARC's desired load force P_Lda (Step 1, Eq. (16),
    :func:`~pvtool.control.arc.step1`) with the estimates ``th`` (th1..th6), evaluated on
    the desired motion itself (no tracking error, so z1 = z2 = 0 and P_Ld = P_Lda)."""
    m = Measured(a.q_d, a.qd_d, 0.0, 0.0)
    return step1(m, a, th, model, P.settings.arc).P_Lda


def meter_in_drop(Q: Any, K: Any, dPt: Any) -> Any:
    """Pressure drop (Pa) at which the flow gain ``K`` (m^3/s/sqrt(Pa)) passes the flow
    ``Q`` (m^3/s; at least 0): the inverse of the orifice law's regularised root,
    reg_sqrt(dP) = dP / (dP^2 + dPt^2)^(1/4) = Q / K, i.e. dP^2 = (r^4 + sqrt(r^8 +
    4 r^4 dPt^2)) / 2 with r = Q / K (dPt in Pa, the laminar transition)."""
    r = ops.fmax(Q, 0.0) / K
    r4 = (r * r) * (r * r)
    return ops.sqrt((r4 + ops.sqrt(r4 * r4 + 4.0 * r4 * dPt * dPt)) / 2.0)


def feed_pressure(feed: Feed, margin: Any, dPt: Any) -> Any:
    """Pump pressure (Pa) a :class:`Feed` needs: the fed chamber's pressure, the drop
    across the fully open meter-in valve at its flow and the ``margin`` (Pa)."""
    return feed.P + meter_in_drop(feed.Q, feed.K, dPt) + margin


def programmable_feeds(ah: Ahead, model: Rig) -> dict[int, Feed | None]:
    """What the supply feeds in each mode of the programmable valve, by mode id (None: no
    supply path, the pump is left at the hydraulic load sense).

    Tracking modes (docs/control.md, "Working modes"), the off-side at P0:

    * T1: the head chamber through v2 at P1 = (F + P0 A2) / A1, flow A1 x' qd;
    * T2: the off-side head at P0 through v2, topped up by (A1 - A2) x' qd (the rod
      chamber's oil crosses through v3);
    * T3: none (the head's oil regenerates into the rod chamber and to tank);
    * T4: the off-side rod chamber at P0 through v4, flow A2 x' |qd|;
    * T5: the rod chamber through v4 at P2 = (P0 A1 - F) / A2, flow A2 x' |qd|;
    * T6: the head chamber through v2 at P1 = (F + dP_regen A2) / (A1 - A2), the rod
      chamber's oil crossing to it, flow (A1 - A2) x' qd
      (:func:`~pvtool.control.regen.head_pressures`).

    Regulation modes (R1, R2, R3): as T1, the head at the pressure that holds the load
    force ahead with the rod at P0. R1 and R2 meter in through v2 to correct the
    position, which a pump at standby, below the holding pressure, would block behind
    its line's check valve for a lag; and a move starts from R3, so the command must
    rise before the mode changes (with the valves shut it costs no supply energy).
    """
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    V = model.valves
    up, down = ops.fmax(ah.xp * ah.qd, 0.0), ops.fmax(-ah.xp * ah.qd, 0.0)
    P1_T1, P1_T6 = head_pressures(ah.F, ah.P0, ah.dP_regen, model)
    head = Feed(P1_T1, A1 * up, full_open_gain(V[1]))
    return {
        T1: head,
        T2: Feed(ah.P0, (A1 - A2) * up, full_open_gain(V[1])),
        T3: None,
        T4: Feed(ah.P0, A2 * down, full_open_gain(V[3])),
        T5: Feed((ah.P0 * A1 - ah.F) / A2, A2 * down, full_open_gain(V[3])),
        T6: Feed(P1_T6, (A1 - A2) * up, full_open_gain(V[1])),
        R1: head,
        R2: head,
        R3: head,
    }


def by_mode(mode: Any, values: dict[int, Any], default: Any) -> Any:
    """The entry of ``values`` (mode id -> value) for the mode id ``mode``, ``default``
    for a mode it does not list (floats or SX)."""
    out = default
    for key, value in values.items():
        out = ops.if_else(mode == key, value, out)
    return out


def four_way_pressure(ah: Ahead, model: Rig, margin: Any) -> Any:
    """Pump pressure (Pa) the four-way valve needs for the motion ahead: the least supply
    pressure at which the spool, at most fully open, passes the flow with the cylinder's
    force ``ah.F``, plus ``margin`` (Pa).

    Its meter-in and meter-out orifices share one spool, the B-port ones at
    ``port_ratio`` r of the A-port ones, and the flows are in the area ratio, so the
    drops are tied: extending (P->A, B->T), P2 - Pt = k^2 (Ps - P1) with k = A2 / (A1 r);
    retracting (P->B, A->T), P1 - Pt = m^2 (Ps - P2) with m = A1 r / A2. With the force
    balance P1 A1 - P2 A2 = F the supply pressure with the fully open spool's meter-in
    drop dP at the flow (:func:`meter_in_drop`) is

        extend:  Ps = (F + (Pt + k^2 dP) A2) / A1 + dP
        retract: Ps = ((Pt + m^2 dP) A1 - F) / A2 + dP

    Against an overrunning load (lowering the boom) this is below the fed chamber's
    pressure: the hydraulic load sense, the command's lower limit, then sets the pump,
    the meter-out edge holds the load and the anti-cavitation check valve fills the fed
    chamber, as on the purely hydraulic pump (the baseline at its cheapest: holding the
    fed chamber at P0 instead cost the symmetric valve 15 % more supply energy on the
    overrunning load, the meter-in drop being (A1/A2)^2 times the meter-out one). The
    direction is the desired velocity's sign ahead (a hold plans as extending: the head
    holding the load, the rod at tank).
    """
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    cv, Pt, dPt = model.conventional, model.supply.Pt, model.dPt
    r, K = cv.port_ratio, full_open_gain(cv)
    k2, m2 = (A2 / (A1 * r)) ** 2, (A1 * r / A2) ** 2
    F = ah.F
    dP_ext = meter_in_drop(A1 * ah.xp * ah.qd, K, dPt)
    dP_ret = meter_in_drop(-A2 * ah.xp * ah.qd, r * K, dPt)
    extend = (F + (Pt + k2 * dP_ext) * A2) / A1 + dP_ext
    retract = ((Pt + m2 * dP_ret) * A1 - F) / A2 + dP_ret
    return ops.if_else(ah.qd >= 0.0, extend, retract) + margin


def ahead_of(d: Desired, th: Any, s1: Step1, P: ArcParams) -> Ahead:
    """:class:`Ahead` of the desired motion ``d``: ``lead tau_p`` ahead (the controller's
    model's pump lag, the settings' lead), the load force of the estimates ``th``
    (:func:`load_force_ahead`) plus the robust part P_Ld - P_Lda of this period's Step 1
    ``s1`` (N)."""
    M = P.model
    a = motion_ahead(d, P.settings.pump.lead * M.supply.tau_p)
    F = load_force_ahead(a, th, M, P) + (s1.P_Ld - s1.P_Lda)
    reg = P.settings.regulator
    return Ahead(lever_arm(a.q_d, M.geometry), a.qd_d, F, reg.P0, reg.dP_regen)


def _command(P_need: Any, F: Any, P: ArcParams) -> PumpCommand:
    """The command ``P_need`` on a load-sensing supply with the law on, else 0."""
    on = ops.if_else(P.settings.pump.on, 1.0, 0.0)
    return PumpCommand(on * P.ls * P_need, F, P_need)


def programmable_pump_command(mode: Any, d: Desired, th: Any, s1: Step1, P: ArcParams
                              ) -> PumpCommand:
    """The programmable valve's pump pressure command (Pa) for the mode id ``mode``, the
    desired motion ``d``, the estimates ``th`` and this period's Step 1 ``s1``
    (:func:`ahead_of`): :func:`feed_pressure` of the mode's :func:`programmable_feeds`
    entry, 0 where the mode feeds nothing (the pump at its hydraulic load sense)."""
    M = P.model
    ah = ahead_of(d, th, s1, P)
    margin = M.supply.margin + P.settings.pump.margin
    need = {mode_id: 0.0 * ah.F if feed is None else feed_pressure(feed, margin, M.dPt)
            for mode_id, feed in programmable_feeds(ah, M).items()}
    return _command(by_mode(mode, need, 0.0 * ah.F), ah.F, P)


def four_way_pump_command(d: Desired, th: Any, s1: Step1, P: ArcParams) -> PumpCommand:
    """The four-way valve's pump pressure command (Pa) for the desired motion ``d``, the
    estimates ``th`` and this period's Step 1 ``s1`` (:func:`ahead_of`):
    :func:`four_way_pressure`."""
    M = P.model
    ah = ahead_of(d, th, s1, P)
    return _command(four_way_pressure(ah, M, M.supply.margin + P.settings.pump.margin),
                    ah.F, P)

"""The plant's stiffness bound: a bound (1/s) on the fastest eigenvalue of the plant over
the next control period, with which the engine's step choice
(:mod:`pvtool.sim.stepchoice`) keeps ``lambda h`` within RK4's stability (in a module of
its own beside :mod:`pvtool.model.plant`, whose
:meth:`~pvtool.model.plant.Plant.stiffness_bound` calls it)."""

from __future__ import annotations

from typing import Any

from pvtool.model import ops
from pvtool.model.arm import inertia
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position
from pvtool.model.valves import reg_sqrt, reg_sqrt_slope, valve_pressure_drops

#: Pressure margin (Pa) above the check valves' cracking point within which the
#: stiffness bound counts their conductance (:func:`stiffness_bound`), on top of
#: the pressure extrapolated over two periods. 0.5 bar made the off-side dips of the fast
#: move (P2 down to 10-60 kPa, falling at 10-50 MPa/s, check valves never open) run at 40
#: substeps for about 45 periods (+22 % RK4 steps); 0.2 bar does not, and the engine
#: agrees with the scipy reference as closely with either in runs that open them.
CHECK_GUARD = 0.2e5
#: Share of the load-sensing pump's flow limit Q_max above which the stiffness bound
#: counts the pump line's pole (:func:`stiffness_bound`): the supply valves' flow at the
#: gain bounds of the period may then reach the limit, where the pump pressure follows
#: the line's compliance instead of the pump's lag.
FLOW_GUARD = 0.8


def stiffness_bound(x: Any, Pp: Any, gains: tuple[Any, ...], p: Any, dx: Any = None,
                    h: Any = None) -> Any:
    """Bound (1/s) on the fastest eigenvalue of the plant over the next period.

    Gershgorin bound of the chamber-pressure Jacobian, beta/V (sum of the valve
    conductances K_i dreg_sqrt/ddP, the cross-port one twice, plus the check valve's
    conductance G where it may open), the valve poles wv (zv + sqrt(zv^2 - 1)) (or wv
    when underdamped), the Coulomb friction's slope at rest and the pump's pole: 1/tau_p,
    and where the supply valves may draw the load-sensing pump's flow limit
    (:data:`FLOW_GUARD`), where the pump pressure follows
    :func:`~pvtool.model.supply.pump_pressure_rate`'s flow-limited branch, the pump
    line's row, 2 beta/V_line (the supply valves' conductances), with the supply valves'
    conductances counted twice in the chambers' rows (their pump pressure column).

    ``x`` the plant state, ``Pp`` its pump pressure (Pa), ``gains`` upper bounds of
    K_1..K_5 (m^3/s/sqrt(Pa)) over the period, ``p`` the
    :class:`~pvtool.model.plant.PlantParams`. A check valve counts when its chamber's
    pressure, or that pressure extrapolated over two periods ``h`` (s) at its rate in
    ``dx`` (the state derivative at ``x``), comes within :data:`CHECK_GUARD` of the
    cracking point Pt - P_crack; without ``dx`` and ``h`` it always counts (a bound
    that is never too small).
    """
    rig = p.rig
    P1, P2 = x[2], x[3]
    V1, V2 = chamber_volumes(cylinder_position(x[0], rig.geometry), rig.cylinder)
    dps = valve_pressure_drops(P1, P2, Pp, rig.supply.Pt)
    g = [k * reg_sqrt_slope(dp, rig.dPt) for k, dp in zip(gains, dps, strict=True)]
    gc = [check_conductance_bound(P, None if dx is None else dx[i], h, p)
          for i, P in ((2, P1), (3, P2))]
    beta = rig.fluid.beta
    sp = rig.supply
    # the load-sensing pump at its flow limit: dPp/dt = beta/V_line (Q_max - Qs), so the
    # pump pressure is a state of the pressure block and the supply valves couple it to
    # the chambers (their conductances count twice in the chambers' rows)
    Qs_bound = (gains[1] * ops.fmax(reg_sqrt(dps[1], rig.dPt), 0.0)
                + gains[3] * ops.fmax(reg_sqrt(dps[3], rig.dPt), 0.0))
    limited = ops.if_else(Qs_bound > FLOW_GUARD * sp.Q_max, p.ls, 0.0 * p.ls)
    lam_p = ops.fmax(beta / V1 * (g[0] + (1.0 + limited) * g[1] + 2.0 * g[2] + gc[0]),
                     beta / V2 * (2.0 * g[2] + (1.0 + limited) * g[3] + g[4] + gc[1]))
    dyn = rig.valve_dynamics
    lam_v = dyn.wv * (dyn.zv + ops.sqrt(ops.fmax(dyn.zv**2 - 1.0, 0.0)))
    fr = rig.friction
    lam_f = fr.Tc / (fr.qd_eps * inertia(rig.arm, p.mL))  # Coulomb slope at rest
    lam_s = p.ls / sp.tau_p  # the pump's pole
    lam_s = ops.fmax(lam_s, limited * 2.0 * beta / sp.V_line * (g[1] + g[3]))  # its line
    return ops.fmax(ops.fmax(ops.fmax(lam_p, lam_v), lam_f), lam_s)


def check_conductance_bound(P: Any, dP: Any, h: Any, p: Any) -> Any:
    """The check valve's conductance G (m^3/s/Pa) if the chamber at ``P`` (Pa), falling
    at ``dP`` (Pa/s), may reach its cracking point within the period ``h`` (s), else 0;
    G when ``dP`` is not given (see :func:`stiffness_bound`)."""
    cv = p.rig.check_valves
    if dP is None:
        return cv.G
    low = ops.fmin(P, P + 2.0 * h * ops.fmin(dP, 0.0))
    return ops.if_else(low < p.rig.supply.Pt - cv.P_crack + CHECK_GUARD, cv.G, 0.0 * cv.G)

"""The two cylinder chambers: volumes, net flows and pressure rates, Eqs. (3)-(4).

    V1/beta P1' = -A1 x' qd + Q1,   V1 = Vh1 + A1 x_L                              (3)
    V2/beta P2' = +A2 x' qd - Q2,   V2 = Vh2 - A2 x_L
    Q1 = Qv2 - Qv1 - Qv3,   Q2 = -Qv3 - Qv4 + Qv5                                  (4)

Written once for floats, numpy arrays and CasADi symbols: the plant, the output-error
model of identification and its validation all call these functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pvtool.model.params import Cylinder
from pvtool.model.valves import FLOW_INCIDENCE


def chamber_volumes(x_L: Any, c: Cylinder) -> tuple[Any, Any]:
    """Chamber volumes (V1, V2) in m^3 at cylinder displacement ``x_L`` (m), Eq. (3):
    V1 = Vh1 + A1 x_L, V2 = Vh2 - A2 x_L."""
    return c.Vh1 + c.A1 * x_L, c.Vh2 - c.A2 * x_L


def _signed_sum(signs: Sequence[float], values: Sequence[Any]) -> Any:
    """sum_i signs[i] values[i] over the non-zero signs, left to right."""
    out = None
    for s, v in zip(signs, values, strict=True):
        if s == 0.0:
            continue
        if out is None:
            out = v if s > 0 else -v
        else:
            out = out + v if s > 0 else out - v
    return out


def chamber_flows(Qv: Sequence[Any]) -> tuple[Any, Any]:
    """Net flows (m^3/s) from the valve flows Qv1..Qv5, Eq. (4): Q1 = Qv2 - Qv1 - Qv3
    into the head chamber, Q2 = -Qv3 - Qv4 + Qv5 out of the rod chamber
    (:data:`~pvtool.model.valves.FLOW_INCIDENCE`)."""
    return _signed_sum(FLOW_INCIDENCE[0], Qv), _signed_sum(FLOW_INCIDENCE[1], Qv)


def pressure_rates(Q1: Any, Q2: Any, V1: Any, V2: Any, c: Cylinder, beta: Any, xp: Any,
                   qd: Any = 1.0) -> tuple[Any, Any]:
    """Chamber pressure rates (dP1, dP2) in Pa/s, Eq. (3).

    Parameters
    ----------
    Q1, Q2 : net flow into the head / out of the rod chamber, m^3/s (Eq. (4))
    V1, V2 : chamber volumes, m^3
    c : the cylinder (areas A1, A2 in m^2)
    beta : effective bulk modulus, Pa, or the pair (head, rod chamber) when it depends on
        the chamber pressures (entrained air, :func:`pvtool.model.fluid.chamber_moduli`)
    xp, qd : the rod velocity dx_L/dt = x'(q) qd as x' (m/rad) and qd (rad/s); a
        measured rod velocity (m/s) is passed as ``xp`` with ``qd`` left at 1
    """
    beta, beta2 = beta if isinstance(beta, tuple) else (beta, beta)
    return beta / V1 * (Q1 - c.A1 * xp * qd), beta2 / V2 * (c.A2 * xp * qd - Q2)

"""Off-side pressure regulators (DESIGN.md §3, paper Eqs. 8-12).

The off-side chamber is held at a low constant pressure ``P0`` by an adaptive robust
flow law with parameters ``thp = [theta_beta, theta_Q] = [beta, beta Q~n]``.

Off-side P2 (rod side; ``Q2`` is the flow out of the rod chamber):

    e = P2 - P0
    Q2M = kp V2 / beta_min e + A2 x' qd - thQ / thb,         Q2Ma = A2 x' qd - thQ / thb
    phi_p = [A2/V2 x' qd - Q2Ma/V2, -1/V2]

Off-side P1 (head side; ``Q1`` is the flow into the head chamber; note the signs):

    e = P1 - P0
    Q1M = -kp V1 / beta_min e + A1 x' qd - thQ / thb,        Q1Ma = A1 x' qd - thQ / thb
    phi_p = [-A1/V1 x' qd + Q1Ma/V1, 1/V1]

Adaptation ``thp' = Proj(Gp phi_p e)``, implemented once per control period ``dt`` as
``thp_next = clip(thp + dt Gp phi_p e, lo, hi)`` (:mod:`pvtool.control.projection`).
All functions accept floats or CasADi SX.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.control.projection import project_step
from pvtool.model import ops


@dataclass(frozen=True)
class RegulatorOutput:
    """Result of one regulator evaluation.

    Attributes
    ----------
    Q : commanded chamber flow Q1M or Q2M (m^3/s), sign convention of Eq. (4)
    Qa : its model-compensation part (m^3/s)
    e : pressure error P_off - P0 (Pa)
    phi : regressor [phi_beta (1/s), phi_Q (1/m^3)]
    """

    Q: Any
    Qa: Any
    e: Any
    phi: tuple[Any, Any]


def _ratio(thp: Any, beta_min: Any) -> Any:
    """thQ / thb with the bulk-modulus estimate guarded away from zero (m^3/s)."""
    return thp[1] / ops.fmax(thp[0], beta_min)


def offside_p2(P2: Any, qd: Any, xp: Any, V2: Any, A2: Any, thp: Any, kp: Any,
               beta_min: Any, P0: Any) -> RegulatorOutput:
    """Rod-side (P2) regulator, Eqs. (8)-(12).

    Parameters
    ----------
    P2 : rod chamber pressure (Pa); qd : boom velocity (rad/s); xp : x'(q) (m/rad)
    V2 : rod chamber volume (m^3); A2 : rod-side area (m^2)
    thp : estimates [beta (Pa), beta Q~2n (Pa m^3/s)]
    kp : gain (1/s); beta_min : lower bound of beta (Pa); P0 : set pressure (Pa)
    """
    e = P2 - P0
    Qa = A2 * xp * qd - _ratio(thp, beta_min)
    Q = kp * V2 / beta_min * e + Qa
    phi = (A2 / V2 * xp * qd - Qa / V2, -1.0 / V2)
    return RegulatorOutput(Q, Qa, e, phi)


def offside_p1(P1: Any, qd: Any, xp: Any, V1: Any, A1: Any, thp: Any, kp: Any,
               beta_min: Any, P0: Any) -> RegulatorOutput:
    """Head-side (P1) regulator: the P2 design applied to
    P1' = beta/V1 (-A1 x' qd + Q1M) + beta Q~1n/V1 (signs differ from the P2 side).

    Parameters as :func:`offside_p2`, with P1 (Pa), V1 (m^3), A1 (m^2) and
    thp = [beta (Pa), beta Q~1n (Pa m^3/s)].
    """
    e = P1 - P0
    Qa = A1 * xp * qd - _ratio(thp, beta_min)
    Q = -kp * V1 / beta_min * e + Qa
    phi = (-A1 / V1 * xp * qd + Qa / V1, 1.0 / V1)
    return RegulatorOutput(Q, Qa, e, phi)


def adapt(thp: Any, out: RegulatorOutput, Gp: Any, dt: Any, lo: Any, hi: Any) -> list[Any]:
    """Estimates after one control period: clip(thp + dt Gp phi_p e, lo, hi)."""
    tau = [out.phi[0] * out.e, out.phi[1] * out.e]
    return project_step([thp[0], thp[1]], [Gp[0], Gp[1]], tau, dt, lo, hi)

"""Off-side pressure regulators, paper Eqs. (8)-(12) (docs/control.md, "Off-side regulator").

The off-side chamber is held at a low constant pressure ``P0`` by an adaptive robust
flow law with parameters ``thp = [theta_beta, theta_Q] = [beta, beta Q~n]``.

Off-side P2 (rod side; ``Q2`` is the flow out of the rod chamber):

    e = P2 - P0,   eI = int e dt (since the mode was entered, while the valve meters)
    Q2M = V2 / beta_min (kp e + ki eI) + A2 x' qd - thQ / thb,   Q2Ma = A2 x' qd - thQ / thb
    phi_p = [A2/V2 x' qd - Q2Ma/V2, -1/V2]

Off-side P1 (head side; ``Q1`` is the flow into the head chamber; note the signs):

    e = P1 - P0
    Q1M = -V1 / beta_min (kp e + ki eI) + A1 x' qd - thQ / thb,  Q1Ma = A1 x' qd - thQ / thb
    phi_p = [-A1/V1 x' qd + Q1Ma/V1, 1/V1]

Adaptation ``thp' = Proj(Gp phi_p e)``, implemented once per control period ``dt`` as
``thp_next = clip(thp + dt Gp phi_p e, lo, hi)`` (:mod:`pvtool.control.projection`).
All functions accept floats or CasADi SX; a regulator's inputs come as a
:class:`RegulatorInput` and its gains as :class:`RegulatorGains`.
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


@dataclass(frozen=True)
class RegulatorInput:
    """What one off-side regulator works on in a control period (floats or SX).

    Attributes
    ----------
    P : off-side chamber pressure (Pa): P2 for :func:`offside_p2`, P1 for
        :func:`offside_p1`
    V : that chamber's volume (m^3)
    A : that chamber's piston area (m^2): A2 or A1
    qd : boom velocity (rad/s)
    xp : x'(q) (m/rad)
    thp : estimates [beta (Pa), beta Q~n (Pa m^3/s)] of that chamber's regulator
    eI : integral of the pressure error P - P0 since the mode was entered (Pa s)
    """

    P: Any
    V: Any
    A: Any
    qd: Any
    xp: Any
    thp: Any
    eI: Any = 0.0


@dataclass(frozen=True)
class RegulatorGains:
    """Gain ``kp`` (1/s), lower bound ``beta_min`` of beta (Pa), set pressure ``P0``
    (Pa) and integral gain ``ki`` (1/s^2) of the off-side regulators."""

    kp: Any
    beta_min: Any
    P0: Any
    ki: Any = 0.0


def _ratio(thp: Any, beta_min: Any) -> Any:
    """thQ / thb with the bulk-modulus estimate guarded away from zero (m^3/s)."""
    return thp[1] / ops.fmax(thp[0], beta_min)


def offside_p2(inp: RegulatorInput, gains: RegulatorGains) -> RegulatorOutput:
    """Rod-side (P2) regulator, Eqs. (8)-(12).

    Parameters
    ----------
    inp : the rod chamber: P2 (Pa), V2 (m^3), A2 (m^2), qd (rad/s), x' (m/rad) and the
        estimates [beta (Pa), beta Q~2n (Pa m^3/s)]
    gains : kp (1/s), beta_min (Pa), P0 (Pa)

    Returns
    -------
    RegulatorOutput
        Q2M (m^3/s, out of the rod chamber), its model part, e (Pa) and the regressor.
    """
    P2, V2, A2, qd, xp, thp = inp.P, inp.V, inp.A, inp.qd, inp.xp, inp.thp
    kp, beta_min = gains.kp, gains.beta_min
    e = P2 - gains.P0
    Qa = A2 * xp * qd - _ratio(thp, beta_min)
    Q = V2 / beta_min * (kp * e + gains.ki * inp.eI) + Qa
    phi = (A2 / V2 * xp * qd - Qa / V2, -1.0 / V2)
    return RegulatorOutput(Q, Qa, e, phi)


def offside_p1(inp: RegulatorInput, gains: RegulatorGains) -> RegulatorOutput:
    """Head-side (P1) regulator: the P2 design applied to
    P1' = beta/V1 (-A1 x' qd + Q1M) + beta Q~1n/V1 (signs differ from the P2 side).

    Parameters
    ----------
    inp : the head chamber: P1 (Pa), V1 (m^3), A1 (m^2), qd (rad/s), x' (m/rad) and the
        estimates [beta (Pa), beta Q~1n (Pa m^3/s)]
    gains : kp (1/s), beta_min (Pa), P0 (Pa)

    Returns
    -------
    RegulatorOutput
        Q1M (m^3/s, into the head chamber), its model part, e (Pa) and the regressor.
    """
    P1, V1, A1, qd, xp, thp = inp.P, inp.V, inp.A, inp.qd, inp.xp, inp.thp
    kp, beta_min = gains.kp, gains.beta_min
    e = P1 - gains.P0
    Qa = A1 * xp * qd - _ratio(thp, beta_min)
    Q = -V1 / beta_min * (kp * e + gains.ki * inp.eI) + Qa
    phi = (-A1 / V1 * xp * qd + Qa / V1, 1.0 / V1)
    return RegulatorOutput(Q, Qa, e, phi)


def adapt(thp: Any, out: RegulatorOutput, Gp: Any, dt: Any, lo: Any, hi: Any) -> list[Any]:
    """Estimates after one control period: clip(thp + dt Gp phi_p e, lo, hi)."""
    tau = [out.phi[0] * out.e, out.phi[1] * out.e]
    return project_step([thp[0], thp[1]], [Gp[0], Gp[1]], tau, dt, lo, hi)

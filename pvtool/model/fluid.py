"""The oil's effective bulk modulus with entrained (undissolved) air.

    1/beta_e(P) = 1/beta + X(p) / (n_air p),   X(p) = alpha0 (P_atm / p)^(1/n_air)

with ``p = P + P_atm`` the absolute pressure (floored at 1 Pa): the series compliance of
the oil (``beta``) and of the air, whose volume per volume of oil ``X`` is ``alpha0`` at
atmospheric pressure and is compressed polytropically (bulk modulus ``n_air p``), the
air volume being small beside the oil's (Merritt, *Hydraulic Control Systems*, Wiley
1967, section 2.6). ``beta_e`` is ``beta`` with ``alpha0 = 0``, close to it at working
pressures and falls to 0 at vacuum. The compliance is linear in ``1/beta`` and
``alpha0``, so stage 1 of identification estimates both by linear least squares
(:mod:`pvtool.identify.estimation.continuity`). Written once for floats, numpy arrays and CasADi
symbols: the plant, the pressure model of identification and its validation call it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from pvtool.model import ops
from pvtool.model.params import Fluid

#: Atmospheric pressure, Pa absolute (gauge 0).
P_ATM = 101325.0


def air_expansion(P: Any, n_air: Any) -> Any:
    """The air's volume relative to its volume at atmospheric pressure, ``X / alpha0 =
    (P_atm/p)^(1/n_air)`` (-), at gauge pressure ``P`` (Pa), ``p = max(P + P_atm, 1 Pa)``."""
    return (P_ATM / ops.fmax(P + P_ATM, 1.0)) ** (1.0 / n_air)


def air_compliance(P: Any, n_air: Any) -> Any:
    """Compliance of the air per unit of ``alpha0``, ``(P_atm/p)^(1/n_air) / (n_air p)``
    (1/Pa), at gauge pressure ``P`` (Pa): ``-d/dP`` of :func:`air_expansion`, so that
    ``air_compliance(P) dP/dt = -d/dt air_expansion(P)``."""
    return air_expansion(P, n_air) / (n_air * ops.fmax(P + P_ATM, 1.0))


def bulk_modulus(P: Any, beta: Any, alpha0: Any, n_air: Any) -> Any:
    """Effective bulk modulus beta_e (Pa) at gauge pressure ``P`` (Pa).

    Parameters
    ----------
    P : gauge pressure, Pa
    beta : the oil's bulk modulus, Pa
    alpha0 : undissolved air by volume at atmospheric pressure, -
    n_air : polytropic exponent of the air, -

    Returns ``beta`` itself when ``alpha0`` is the number 0 (no air: the model of the
    paper's Eq. (3)).
    """
    if isinstance(alpha0, int | float) and alpha0 == 0.0:
        return beta
    return 1.0 / (1.0 / beta + alpha0 * air_compliance(P, n_air))


def without_air(params: Any) -> Any:
    """Plant parameters ``params`` (with a ``rig``) whose ``alpha0`` is the number 0, so
    that :func:`bulk_modulus` is the constant ``beta`` even where the other parameters are
    CasADi symbols (a compiled plant without air has no air terms)."""
    rig = params.rig
    fluid = dataclasses.replace(rig.fluid, alpha0=0.0)
    return dataclasses.replace(params, rig=dataclasses.replace(rig, fluid=fluid))


def chamber_moduli(P1: Any, P2: Any, fluid: Fluid) -> tuple[Any, Any]:
    """(beta_e(P1), beta_e(P2)) in Pa of ``fluid`` (numbers or CasADi symbols) at the
    chamber pressures P1, P2 (Pa gauge)."""
    return (bulk_modulus(P1, fluid.beta, fluid.alpha0, fluid.n_air),
            bulk_modulus(P2, fluid.beta, fluid.alpha0, fluid.n_air))

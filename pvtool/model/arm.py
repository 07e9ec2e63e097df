"""Boom dynamics, Eq. (2): M(mL) qdd = x'(q) PL - Gc(q) - mL g lg(q) - Df qd + T."""

from __future__ import annotations

from typing import Any

from pvtool.model import ops
from pvtool.model.params import Arm


def inertia(arm: Arm, mL: Any) -> Any:
    """M(mL) = Jc + mL le^2 in kg m^2 for payload mass ``mL`` in kg."""
    return arm.Jc + mL * arm.le**2


def boom_gravity_torque(q: Any, arm: Arm) -> Any:
    """Gc(q) = Gc0 cos(q) in N m."""
    return arm.Gc0 * ops.cos(q)


def payload_lever(q: Any, arm: Arm) -> Any:
    """lg(q) = le cos(q + psi) in m."""
    return arm.le * ops.cos_sum(q, arm.psi)


def potential_energy(q: Any, arm: Arm, mL: Any) -> Any:
    """Potential energy (J) of the boom and payload, Gc0 sin(q) + mL g le sin(q + psi),
    relative to q = 0 (and q = -psi for the payload): its q-derivative is the gravity
    torque Gc(q) + mL g lg(q) of Eq. (2)."""
    return arm.Gc0 * ops.sin(q) + mL * arm.g * arm.le * ops.sin_sum(q, arm.psi)


def coulomb(v: Any, F: Any, v_eps: Any) -> Any:
    """Smooth Coulomb friction F v / sqrt(v^2 + v_eps^2) (units of ``F``) at the speed
    ``v``: +-F beyond |v| >> v_eps, fading linearly to 0 at rest (no NaN derivative)."""
    return F * v / ops.sqrt(v * v + v_eps * v_eps)


def load_force(P1: Any, P2: Any, A1: Any, A2: Any) -> Any:
    """PL = P1 A1 - P2 A2 in N (pressures in Pa, areas in m^2)."""
    return P1 * A1 - P2 * A2


def boom_acceleration(q: Any, qd: Any, PL: Any, xp: Any, arm: Arm, mL: Any,
                      T: Any = 0.0) -> Any:
    """qdd in rad/s^2 from Eq. (2).

    Parameters
    ----------
    q, qd : boom angle (rad) and velocity (rad/s)
    PL : load force P1 A1 - P2 A2 (N)
    xp : x'(q) (m/rad)
    mL : payload (kg); T : disturbance torque (N m)
    """
    torque = (xp * PL - boom_gravity_torque(q, arm) - mL * arm.g * payload_lever(q, arm)
              - arm.Df * qd + T)
    return torque / inertia(arm, mL)


def holding_load_force(q: Any, xp: Any, arm: Arm, mL: Any) -> Any:
    """PL in N that holds the boom still at ``q``: (Gc + mL g lg) / x'."""
    return (boom_gravity_torque(q, arm) + mL * arm.g * payload_lever(q, arm)) / xp

"""A "truth" plant for synthetic rig logs: the model plus what a real rig has and the
model does not.

:class:`TruthPlant` is a :class:`pvtool.model.plant.ProgrammableValvePlant` (same state
layout, same signal keys, runs in :class:`pvtool.sim.engine.Engine`) with

* Coulomb friction of the cylinder seals, a force ``Fc * v / sqrt(v^2 + v_eps^2)``
  against the rod velocity ``v = x' qd`` (a smooth sign, N);
* a tank pressure that is an *input*: the command ``u[6]``, after the valve commands and
  the pump pressure command, is the tank pressure at the valve block (Pa gauge), so the
  caller can feed a ripple
  (:func:`tank_pressure` gives ``Pt + amplitude sin(2 pi f t)``);
* entrained (undissolved) air in the oil: the chamber pressure rates of the model,
  written with the oil's bulk modulus ``beta``, are scaled by
  ``beta_e(P) / beta`` (:func:`effective_bulk_modulus`), which is close to 1 at
  working pressures and falls to 0 at vacuum, so a chamber that expands faster than it
  is filled drops towards absolute zero (-1.013 bar gauge) without crossing it
  (cavitation) and recovers when it is filled again.

Its numbers are :class:`TruthParams`, carried in :class:`TruthPlantParams` (a
:class:`~pvtool.model.plant.PlantParams` with one more field), so that the engine passes
them as inputs like every other parameter.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pvtool.model import ops
from pvtool.model.arm import coulomb, inertia
from pvtool.model.plant import PlantParams, ProgrammableValvePlant


@dataclass(frozen=True)
class TruthParams:
    """What the truth plant adds to the model (gauge pressures).

    Attributes
    ----------
    Fc : float
        Coulomb friction force of the cylinder seals, N.
    v_eps : float
        Rod velocity below which the friction fades linearly to zero, m/s.
    alpha0 : float
        Volume fraction of undissolved air at atmospheric pressure, -.
    n_air : float
        Polytropic exponent of the air (1 isothermal, 1.4 adiabatic), -.
    P_atm : float
        Atmospheric pressure (gauge 0), Pa absolute.
    Pt_ripple : float
        Amplitude of the tank-pressure ripple, Pa.
    ripple_hz : float
        Frequency of the tank-pressure ripple, Hz.
    """

    Fc: float = 180.0
    v_eps: float = 2.0e-3
    alpha0: float = 1.0e-4
    n_air: float = 1.4
    P_atm: float = 101325.0
    Pt_ripple: float = 2.0e4
    ripple_hz: float = 23.0


@dataclass(frozen=True)
class TruthPlantParams(PlantParams):
    """:class:`PlantParams` plus the :class:`TruthParams` of the truth plant."""

    extra: TruthParams = field(default_factory=TruthParams)


def effective_bulk_modulus(P: Any, beta: Any, alpha0: Any, n_air: Any, P_atm: Any) -> Any:
    """Effective bulk modulus (Pa) of oil with undissolved air at gauge pressure ``P`` (Pa).

    ``beta_e = beta (1 + X) / (1 + X beta / (n_air p))``, ``X = alpha0 / (1 - alpha0)
    (P_atm / p)^(1 / n_air)`` the air-to-oil volume ratio at the absolute pressure
    ``p = P + P_atm`` (floored at 1 Pa): the series compliance of oil (``beta``) and air
    compressed polytropically (``n_air p``, its volume ``X`` times the oil's), Merritt,
    *Hydraulic Control Systems* (Wiley 1967) section 2.6, in the form without air
    dissolving of Gholizadeh, Burton and Schoenau, "Fluid bulk modulus: comparison of
    low pressure models", Int. J. Fluid Power 13(1), 2012. ``beta_e`` tends to ``beta``
    at high pressure and to 0 (as ``n_air p``) at vacuum. Floats, numpy or CasADi.
    """
    p = ops.fmax(P + P_atm, 1.0)
    X = alpha0 / (1.0 - alpha0) * (P_atm / p) ** (1.0 / n_air)
    return beta * (1.0 + X) / (1.0 + X * beta / (n_air * p))


def _air_factor_slope(P: Any, e: TruthParams, beta: Any) -> Any:
    """|d(beta_e / beta)/dP| (1/Pa) of :func:`effective_bulk_modulus`, in closed form:
    with ``f = (1 + X) / (1 + Y)``, ``Y = X beta / (n p)``, ``dX/dp = -X / (n p)`` and
    ``dY/dp = -Y (1 + 1/n) / p``."""
    p = ops.fmax(P + e.P_atm, 1.0)
    X = e.alpha0 / (1.0 - e.alpha0) * (e.P_atm / p) ** (1.0 / e.n_air)
    Y = X * beta / (e.n_air * p)
    f = (1.0 + X) / (1.0 + Y)
    dlog = -X / (e.n_air * p * (1.0 + X)) + Y * (1.0 + 1.0 / e.n_air) / (p * (1.0 + Y))
    return ops.fabs(f * dlog)


def tank_pressure(t: np.ndarray, Pt_mean: float, extra: TruthParams) -> np.ndarray:
    """Tank pressure at the valve block (Pa gauge) at times ``t`` (s), with ripple."""
    t = np.asarray(t, dtype=float)
    return Pt_mean + extra.Pt_ripple * np.sin(2.0 * np.pi * extra.ripple_hz * t)


class TruthPlant(ProgrammableValvePlant):
    """Programmable-valve plant with friction, tank-pressure input and entrained air.

    Commands: ``v1..v5`` (V), ``P_cmd`` (the pump pressure command, Pa) and ``Pt`` (tank
    pressure at the valve block, Pa gauge; it replaces ``rig.supply.Pt``). Parameters: a
    :class:`TruthPlantParams`.
    """

    n_u = 7
    command_names = ("v1", "v2", "v3", "v4", "v5", "P_cmd", "Pt")

    def clip_commands(self, u, p):
        return [*super().clip_commands(u, p), u[6]]

    @staticmethod
    def _with_tank(p: TruthPlantParams, u: Any) -> TruthPlantParams:
        rig = p.rig
        supply = dataclasses.replace(rig.supply, Pt=u[6])
        return dataclasses.replace(p, rig=dataclasses.replace(rig, supply=supply))

    def signals(self, x: Any, u: Any, p: TruthPlantParams, fed: Any = None
                ) -> dict[str, Any]:
        """Signals of the base plant with the tank pressure ``u[6]``, friction in ``qdd``
        and the entrained air in ``dP1``, ``dP2`` (same keys and units; ``fed`` as
        there)."""
        s = super().signals(x, u, self._with_tank(p, u), fed)
        e = p.extra
        v_rod = s["xp"] * x[1]
        s["qdd"] = s["qdd"] - s["xp"] * coulomb(v_rod, e.Fc, e.v_eps) / inertia(
            p.rig.arm, p.mL)
        beta = p.rig.fluid.beta
        for key, P in (("dP1", x[2]), ("dP2", x[3])):
            s[key] = s[key] * effective_bulk_modulus(P, beta, e.alpha0, e.n_air,
                                                     e.P_atm) / beta
        return s

    def stiffness_bound(self, x: Any, u: Any, p: TruthPlantParams, dx: Any = None,
                        h: Any = None) -> Any:
        """The base plant's bound (with the tank pressure input; ``dx``, ``h`` as there;
        the air only lowers the modulus, beta_e <= beta) raised by the slope of the air
        factor beta_e / beta times the model's pressure rate and by the friction slope at
        rest (1/s)."""
        p_in = self._with_tank(p, u)
        lam = super().stiffness_bound(x, u, p_in, dx, h)
        raw = super().signals(x, u, p_in)
        e = p.extra
        for P, dP in ((x[2], raw["dP1"]), (x[3], raw["dP2"])):
            lam = ops.fmax(lam, _air_factor_slope(P, e, p.rig.fluid.beta) * ops.fabs(dP))
        lam_f = e.Fc / e.v_eps * raw["xp"] ** 2 / inertia(p.rig.arm, p.mL)
        return ops.fmax(lam, lam_f)

"""A "truth" plant for synthetic rig logs: the model plus what a real rig has and the
model does not.

:class:`TruthPlant` is a :class:`pvtool.model.plant.ProgrammableValvePlant` (same state
layout, same signal keys, runs in :class:`pvtool.sim.engine.Engine`) with

* Coulomb friction of the cylinder seals, a force ``Fc * v / sqrt(v^2 + v_eps^2)``
  against the rod velocity ``v = x' qd`` (a smooth sign, N);
* a tank pressure that is an *input*: the sixth command ``u[5]`` is the tank pressure
  at the valve block (Pa gauge), so the caller can feed a ripple
  (:func:`tank_pressure` gives ``Pt + amplitude sin(2 pi f t)``);
* a pressure floor near the vapour pressure: as a chamber pressure approaches
  ``P_vap`` (gauge) its falling rate is faded out smoothly, so the pressure cannot
  drop below about ``P_vap`` (cavitation); rising rates are untouched.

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
    P_vap : float
        Pressure floor (vapour / air-release pressure), Pa gauge.
    floor_width : float
        Width of the smooth transition of the floor, Pa.
    Pt_ripple : float
        Amplitude of the tank-pressure ripple, Pa.
    ripple_hz : float
        Frequency of the tank-pressure ripple, Hz.
    """

    Fc: float = 180.0
    v_eps: float = 2.0e-3
    P_vap: float = -0.85e5
    floor_width: float = 4.0e4
    Pt_ripple: float = 2.0e4
    ripple_hz: float = 23.0


@dataclass(frozen=True)
class TruthPlantParams(PlantParams):
    """:class:`PlantParams` plus the :class:`TruthParams` of the truth plant."""

    extra: TruthParams = field(default_factory=TruthParams)


def floored_rate(P: Any, dP: Any, P_vap: Any, width: Any) -> Any:
    """Pressure rate (Pa/s) with falling rates faded out as ``P`` nears ``P_vap`` (Pa).

    The fade factor is the cubic smoothstep of ``(P - P_vap) / width`` clipped to [0, 1]:
    1 above ``P_vap + width``, 0 at and below ``P_vap``, continuously differentiable.
    """
    z = ops.clip((P - P_vap) / width, 0.0, 1.0)
    fade = z * z * (3.0 - 2.0 * z)
    return ops.fmax(dP, 0.0) + fade * ops.fmin(dP, 0.0)


def tank_pressure(t: np.ndarray, Pt_mean: float, extra: TruthParams) -> np.ndarray:
    """Tank pressure at the valve block (Pa gauge) at times ``t`` (s), with ripple."""
    t = np.asarray(t, dtype=float)
    return Pt_mean + extra.Pt_ripple * np.sin(2.0 * np.pi * extra.ripple_hz * t)


class TruthPlant(ProgrammableValvePlant):
    """Programmable-valve plant with friction, tank-pressure input and pressure floor.

    Commands: ``v1..v5`` (V) and ``Pt`` (tank pressure at the valve block, Pa gauge; it
    replaces ``rig.supply.Pt``). Parameters: a :class:`TruthPlantParams`.
    """

    n_u = 6
    command_names = ("v1", "v2", "v3", "v4", "v5", "Pt")

    def clip_commands(self, u, p):
        return [*super().clip_commands(u, p), u[5]]

    @staticmethod
    def _with_tank(p: TruthPlantParams, u: Any) -> TruthPlantParams:
        rig = p.rig
        supply = dataclasses.replace(rig.supply, Pt=u[5])
        return dataclasses.replace(p, rig=dataclasses.replace(rig, supply=supply))

    def signals(self, x: Any, u: Any, p: TruthPlantParams) -> dict[str, Any]:
        """Signals of the base plant with the tank pressure ``u[5]``, friction in ``qdd``
        and the pressure floor in ``dP1``, ``dP2`` (same keys and units)."""
        s = super().signals(x, u, self._with_tank(p, u))
        e = p.extra
        v_rod = s["xp"] * x[1]
        s["qdd"] = s["qdd"] - s["xp"] * coulomb(v_rod, e.Fc, e.v_eps) / inertia(
            p.rig.arm, p.mL)
        s["dP1"] = floored_rate(x[2], s["dP1"], e.P_vap, e.floor_width)
        s["dP2"] = floored_rate(x[3], s["dP2"], e.P_vap, e.floor_width)
        return s

    def stiffness_bound(self, x: Any, u: Any, p: TruthPlantParams, dx: Any = None,
                        h: Any = None) -> Any:
        """The base plant's bound (with the tank pressure input; ``dx``, ``h`` as there)
        raised by the floor's fade slope times the falling rate and by the friction slope
        at rest (1/s)."""
        p_in = self._with_tank(p, u)
        lam = super().stiffness_bound(x, u, p_in, dx, h)
        raw = super().signals(x, u, p_in)
        e = p.extra
        for P, dP in ((x[2], raw["dP1"]), (x[3], raw["dP2"])):
            z = ops.clip((P - e.P_vap) / e.floor_width, 0.0, 1.0)
            lam = ops.fmax(lam, 6.0 * z * (1.0 - z) / e.floor_width * ops.fabs(
                ops.fmin(dP, 0.0)))
        lam_f = e.Fc / e.v_eps * raw["xp"] ** 2 / inertia(p.rig.arm, p.mL)
        return ops.fmax(lam, lam_f)

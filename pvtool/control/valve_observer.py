"""The controller's copy of the valve dynamics, and lead on the requested flows.

The cartridge valves follow their commands through wv^2 / (s^2 + 2 zv wv s + wv^2),
Eq. (6), a lag of about 2 zv / wv = 5.8 ms on the nominal rig. The paper's controller
neglects it; on the fast move (5 rad/s^2) a flow that lags the request by that much
leaves the off-side pressure about tau A2 x' qdd beta / (kp V2) ~ 170 kPa off P0
(docs/control.md, "Valve level"). Two remedies, both here:

* :func:`observer_step`: the controller integrates each valve's model from its own
  commands, so it knows the openings the valves have *now* (no measurement needed: the
  commands are its own); the split of T2/T3 uses the flow at those openings. In the
  engine the step is the exact zero-order-hold discretisation :class:`ValveStep` of the
  same dynamics, computed once per run (:func:`valve_step`) from :func:`observer_step`.
* :func:`flow_lead`: the requested chamber flows are advanced by the lag, Q + tau dQ/dt,
  with dQ/dt = A x' qdd_r from the reference acceleration of Step 1 (the flow a chamber
  needs grows with the boom's acceleration), tau = 2 zv / wv + dt / 2 (the valve lag
  plus half the zero-order hold).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pvtool.model import ops
from pvtool.model.params import ValveDynamics
from pvtool.model.valves import valve_acceleration

#: RK4 steps per control period of the observer (wv h = 0.09 at 1 ms: exact to 1e-7).
OBSERVER_SUBSTEPS = 4


def observer_step(x: Sequence[Any], xd: Sequence[Any], v: Sequence[Any], dyn: ValveDynamics,
                  dt: Any, substeps: int = OBSERVER_SUBSTEPS) -> tuple[list[Any], list[Any]]:
    """Openings (V) and opening rates (V/s) of the valves after one control period
    ``dt`` (s) with the commands ``v`` (V) held, Eq. (6), by RK4 substeps.

    Parameters
    ----------
    x, xd : estimated openings and rates at the start of the period
    v : commands sent for the period (already clipped to the valve range)
    dyn : the controller's model of the valve dynamics (wv in rad/s, zv)
    dt : control period, s
    substeps : RK4 steps over ``dt``
    """
    h = dt / substeps
    xs, xds = list(x), list(xd)
    for _ in range(substeps):
        for i, vi in enumerate(v):
            a, b = xs[i], xds[i]

            def f(p, q, vi=vi):
                return q, valve_acceleration(p, q, vi, dyn)

            k1 = f(a, b)
            k2 = f(a + h / 2 * k1[0], b + h / 2 * k1[1])
            k3 = f(a + h / 2 * k2[0], b + h / 2 * k2[1])
            k4 = f(a + h * k3[0], b + h * k3[1])
            xs[i] = a + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            xds[i] = b + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return xs, xds


@dataclass(frozen=True)
class ValveStep:
    """The valve dynamics over a fixed interval with the command held, as the linear map
    ``[x, xd]_next = A [x, xd] + B v`` (A row-major: a11, a12, a21, a22; B: b1, b2)."""

    a11: Any
    a12: Any
    a21: Any
    a22: Any
    b1: Any
    b2: Any

    def apply(self, x: Any, xd: Any, v: Any) -> tuple[Any, Any]:
        """Opening (V) and rate (V/s) at the end of the interval."""
        return (self.a11 * x + self.a12 * xd + self.b1 * v,
                self.a21 * x + self.a22 * xd + self.b2 * v)


def valve_step(dyn: ValveDynamics, interval: Any, substeps: int = 16) -> ValveStep:
    """:class:`ValveStep` of Eq. (6) over ``interval`` (s): the responses to the unit
    states and the unit command, each by :func:`observer_step` with ``substeps`` RK4
    steps (the dynamics are linear, so three responses give the map; numbers or CasADi
    symbols, computed once per run)."""
    (a11, a12, b1), (a21, a22, b2) = observer_step([1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                                                   [0.0, 0.0, 1.0], dyn, interval, substeps)
    return ValveStep(a11, a12, a21, a22, b1, b2)


def predicted_opening(x: Any, xd: Any, v: Any, dyn: ValveDynamics, horizon: Any) -> Any:
    """Opening (V) a valve at ``x`` (V) moving at ``xd`` (V/s) reaches ``horizon`` s ahead
    with the command ``v`` (V) held, Eq. (6) by two RK4 steps: where the flow of a valve
    whose command changes now will be when another valve's change has taken effect."""
    xs, _ = observer_step([x], [xd], [v], dyn, horizon, substeps=2)
    return xs[0]


def valve_lag(dyn: ValveDynamics, dt: Any) -> Any:
    """Effective delay (s) of a valve's flow behind its command: 2 zv / wv (the
    second-order lag's low-frequency delay) plus dt / 2 (zero-order hold)."""
    return 2.0 * dyn.zv / dyn.wv + 0.5 * dt


def flow_lead(A1: Any, A2: Any, xp: Any, qdd_r: Any, tau: Any) -> tuple[Any, Any]:
    """Lead (m^3/s) to add to the requested Q1M and Q2M: tau A1 x' qdd_r into the head
    chamber and tau A2 x' qdd_r out of the rod chamber (both grow with the cylinder's
    acceleration in every mode), ``tau`` from :func:`valve_lag` times the lead factor."""
    return tau * A1 * xp * qdd_r, tau * A2 * xp * qdd_r


def clip_commands(v: Sequence[Any], v_min: Sequence[Any], v_max: Sequence[Any]) -> list[Any]:
    """Commands clipped to the valve range, as the valves take them (V)."""
    return [ops.clip(a, lo, hi) for a, lo, hi in zip(v, v_min, v_max, strict=True)]

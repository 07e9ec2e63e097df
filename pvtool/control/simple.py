"""Proportional position control with velocity feed-forward that opens the
conventional meter-in/meter-out valve pair for the direction of motion (v2 + v5 to
raise, v1 + v4 to lower; on the four-way valve, the spool), with deadband compensation.

u = kff qd_d + kp (q_d - q) + kd (qd_d - qd)   (V above the deadband)

A baseline without a model: it does not regulate chamber pressures and does not
command the pump (its pump pressure command is 0, the purely hydraulic load sense; the
``position`` and ``position-conventional`` entries of :mod:`pvtool.control.registry`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvtool.control.base import Controller
from pvtool.control.trajectory import TrajectorySpec, evaluate
from pvtool.model import ops
from pvtool.model.valves import spool_map


@dataclass(frozen=True)
class PositionGains:
    """Gains: ``kp`` in V/rad, ``kd`` and ``kff`` in V/(rad/s); ``u_min`` (V) is the command
    magnitude below which all valves stay closed; ``deadband`` (V) is added to open."""

    kp: float = 10.0
    kd: float = 0.0
    kff: float = 2.5
    u_min: float = 0.02
    deadband: float = 2.0
    v_max: float = 10.0


class PositionController(Controller):
    """Direction-switching proportional controller (see module docstring).

    Logs ``q_d`` (rad) and ``z1 = q - q_d`` (rad).
    """

    name = "position"
    exo_names = ("q_d", "qd_d")
    log_names = ("q_d", "z1")

    def __init__(self, trajectory: TrajectorySpec, gains: PositionGains | None = None,
                 plant_kind: str = "programmable") -> None:
        self.trajectory = trajectory
        self.gains = gains or PositionGains()
        self.plant_kind = plant_kind

    @property
    def params(self) -> PositionGains:
        return self.gains

    def step(self, t, y, c, w, P):
        q_d, qd_d = w[0], w[1]
        u = P.kff * qd_d + P.kp * (q_d - y[0]) + P.kd * (qd_d - y[1])
        mag = ops.if_else(ops.fabs(u) > P.u_min, ops.fmin(P.deadband + ops.fabs(u), P.v_max),
                          0.0)
        up = ops.if_else(u > 0, mag, 0.0)
        down = ops.if_else(u < 0, mag, 0.0)
        if self.plant_kind == "conventional":
            cmd = [up - down]
        else:
            cmd = list(spool_map(up, down, 0.0 * up))
        return [*cmd, 0.0 * u], [], {"q_d": q_d, "z1": y[0] - q_d}

    def exogenous(self, t: np.ndarray) -> np.ndarray:
        s = evaluate(self.trajectory, t)
        return np.vstack([s.q_d, s.qd_d])

    def structure_key(self) -> str:
        return f"{super().structure_key()}:{self.plant_kind}"

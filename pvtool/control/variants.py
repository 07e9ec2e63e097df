"""The three ARC controllers compared in the paper, as engine controllers.

* ``offside`` (this paper): working-mode selection, off-side pressure regulator, ARC
  motion controller using the measured off-side pressure and the regulator's flow in
  (19)/(22), pressure-compensated inverse mapping to v1..v5.
* ``constp0`` (the authors' earlier design): the same, but the motion controller takes
  the off-side pressure as the constant P0 (PL built with P0, the off-side chamber's
  terms dropped from (19)); the off-side regulator still runs.
* ``conventional``: a four-way valve with linked orifices (one spool command) under an
  ARC of the same structure; the spool opening comes from the net flow demand through
  the conventional valve's inverse map (:func:`pvtool.control.inverse_map.conventional_command`).

Every controller logs (besides extras) ``q_d, qd_d, z1, z2, z3, P_Ld, P_Lda, mode, Q1M,
Q2M, Q_off, th1..th6, thp1, thp2, clip`` -- see :data:`LOG_NAMES`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from pvtool.control.arc import (
    ArcGains,
    ArcParams,
    adaptation_function,
    desired_load_force_gradient,
    estimate_bounds,
    initial_estimates,
    pressure_terms,
    step1,
    step2,
)
from pvtool.control.base import Controller
from pvtool.control.inverse_map import conventional_command, programmable_commands
from pvtool.control.modes import (
    R3,
    T1,
    T4,
    T5,
    WORKING_P2,
    ModeThresholds,
    is_mode,
    select_mode,
)
from pvtool.control.projection import project_step
from pvtool.control.regulator import adapt, offside_p1, offside_p2
from pvtool.control.trajectory import TrajectorySpec, evaluate
from pvtool.errors import InputError
from pvtool.model import ops
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.params import Rig
from pvtool.model.plant import prepare_rig

__all__ = [
    "ARC_CONTROLLERS",
    "LOG_NAMES",
    "ArcGains",
    "ArcParams",
    "ConventionalArcController",
    "ProgrammableArcController",
    "build_arc_controller",
]

#: Names accepted by :func:`build_arc_controller`.
ARC_CONTROLLERS = ("offside", "constp0", "conventional")

#: Signals logged by every ARC controller (SI units; mode is the id 1..8).
LOG_NAMES = (
    "q_d", "qd_d", "z1", "z2", "z3", "P_Ld", "P_Lda", "mode", "Q1M", "Q2M", "Q_off",
    "th1", "th2", "th3", "th4", "th5", "th6", "thp1", "thp2", "clip",
    "x_err", "e_off", "PLd_dot",
)

_EXO = ("q_d", "qd_d", "qdd_d", "qddd_d")
_TH = ("th1", "th2", "th3", "th4", "th5", "th6")


class _ArcBase(Controller):
    """Shared parts: parameters, trajectory samples, estimate state."""

    exo_names = _EXO
    log_names = LOG_NAMES

    def __init__(self, model: Rig, trajectory: TrajectorySpec, gains: ArcGains | None = None,
                 thresholds: ModeThresholds | None = None, dt: float = 1.0e-3) -> None:
        self.trajectory = trajectory
        self._params = ArcParams(model, gains or ArcGains(), thresholds or ModeThresholds(),
                                 float(dt))

    @property
    def params(self) -> ArcParams:
        return self._params

    def exogenous(self, t: np.ndarray) -> np.ndarray:
        s = evaluate(self.trajectory, t)
        return np.vstack([s.q_d, s.qd_d, s.qdd_d, s.qddd_d])

    def structure_key(self) -> str:
        return f"{super().structure_key()}:{self.name}"

    def prepare(self, P: ArcParams) -> ArcParams:
        """The controller's model with its valve maps and inverses precomputed."""
        return replace(P, model=prepare_rig(P.model))

    @staticmethod
    def _geometry(y: Any, w: Any, P: ArcParams) -> dict[str, Any]:
        M = P.model
        q = y[0]
        x_L = cylinder_position(q, M.geometry)
        V1, V2 = chamber_volumes(x_L, M.cylinder)
        return {"xp": lever_arm(q, M.geometry), "V1": V1, "V2": V2,
                "x_err": x_L - cylinder_position(w[0], M.geometry),
                "xd_vel": lever_arm(w[0], M.geometry) * w[1]}


class ProgrammableArcController(_ArcBase):
    """ARC coordinate controller of the programmable valve (``offside`` or ``constp0``).

    Controller state: ``mode`` (id of the previous period), th1..th6, the P2 regulator's
    [beta, beta Q~2] (``thb2, thQ2``) and the P1 regulator's (``thb1, thQ1``). Logs
    ``thp1, thp2`` are the active regulator's [beta, beta Q~] estimates, ``Q_off`` its
    flow, ``e_off`` its pressure error (Pa); in R3 the P2 regulator's values are logged
    and ``Q1M = Q2M = Q_off = 0``.

    Parameters
    ----------
    model : the controller's model of the rig
    trajectory : desired motion
    gains, thresholds : :class:`ArcGains`, :class:`ModeThresholds` (defaults: paper's)
    dt : control period (s); must equal the engine's
    variant : ``offside`` or ``constp0``
    """

    plant_kind = "programmable"
    state_names = ("mode", *_TH, "thb2", "thQ2", "thb1", "thQ1")

    def __init__(self, model: Rig, trajectory: TrajectorySpec, gains: ArcGains | None = None,
                 thresholds: ModeThresholds | None = None, dt: float = 1.0e-3,
                 variant: str = "offside") -> None:
        if variant not in ("offside", "constp0"):
            raise InputError(f"unknown programmable-valve ARC variant {variant!r}; choose "
                             "offside or constp0")
        super().__init__(model, trajectory, gains, thresholds, dt)
        self.name = variant

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        th, thp = initial_estimates(self._params.model, self._params.gains, y0)
        return np.array([float(R3), *th, *thp, *thp])

    def step(self, t, y, c, w, P: ArcParams):
        M, g = P.model, P.gains
        A1, A2 = M.cylinder.A1, M.cylinder.A2
        q, qd, P1, P2 = y[0], y[1], y[2], y[3]
        q_d, qd_d, qdd_d, qddd_d = w[0], w[1], w[2], w[3]
        geo = self._geometry(y, w, P)
        xp, V1, V2 = geo["xp"], geo["V1"], geo["V2"]
        th = [c[1 + i] for i in range(6)]
        thp2, thp1 = [c[7], c[8]], [c[9], c[10]]
        lo, hi, plo, phi_ = estimate_bounds(M, g)
        beta_min = lo[3]
        const = self.name == "constp0"

        s1 = step1(q, qd, q_d, qd_d, qdd_d, th, M, g)
        r2 = offside_p2(P2, qd, xp, V2, A2, thp2, g.kp, beta_min, g.P0)
        r1 = offside_p1(P1, qd, xp, V1, A1, thp1, g.kp, beta_min, g.P0)
        grad = desired_load_force_gradient(q, qd, q_d, qd_d, qdd_d, th, M, g)
        # Working side P1 (off-side P2).
        PL_a = P1 * A1 - (g.P0 if const else P2) * A2
        t_a = pressure_terms(V1, V2, M, head=True, rod=not const)
        s2a = step2(s1, grad, q, qd, qd_d, qdd_d, qddd_d, PL_a, t_a, th, M, g)
        Q1M_a = (s2a.N - t_a.c2 * r2.Q) / t_a.c1
        # Working side P2 (off-side P1).
        PL_b = (g.P0 if const else P1) * A1 - P2 * A2
        t_b = pressure_terms(V1, V2, M, head=not const, rod=True)
        s2b = step2(s1, grad, q, qd, qd_d, qdd_d, qddd_d, PL_b, t_b, th, M, g)
        Q2M_b = (s2b.N - t_b.c1 * r1.Q) / t_b.c2

        mode = select_mode(c[0], geo["xd_vel"], s1.P_Lda, P1, P2, geo["x_err"],
                           P.thresholds, x_vel=xp * qd, Q1M=Q1M_a)
        ws2 = is_mode(mode, WORKING_P2)
        active = mode != R3
        ws1 = ops.if_else(ws2, 0.0, ops.if_else(active, 1.0, 0.0))

        ie = ops.if_else
        zero = 0.0 * q
        Q1M = ie(active, ie(ws2, r1.Q, Q1M_a), zero)
        Q2M = ie(active, ie(ws2, Q2M_b, r2.Q), zero)
        cmd = programmable_commands(mode, Q1M, Q2M, P1, P2, M, g.makeup[0], g.makeup[1],
                                    g.v_ready)

        tau_a = adaptation_function(s1, s2a, g)
        tau_b = adaptation_function(s1, s2b, g)
        tau = [ie(ws2, b, a) for a, b in zip(tau_a, tau_b, strict=True)]
        dt_on = P.dt * ie(active, 1.0, 0.0)
        th_next = project_step(th, g.G, tau, dt_on, lo, hi)
        thp2_next = adapt(thp2, r2, g.Gp, P.dt * ws1, plo, phi_)
        thp1_next = adapt(thp1, r1, g.Gp, P.dt * ie(ws2, 1.0, 0.0), plo, phi_)
        c_next = [mode, *th_next, *thp2_next, *thp1_next]

        z3 = ie(ws2, s2b.z3, s2a.z3)
        PLd_dot = ie(ws2, s2b.PLd_dot, s2a.PLd_dot)
        Q_off = ie(active, ie(ws2, r1.Q, r2.Q), zero)
        e_off = ie(ws2, r1.e, r2.e)
        thp = [ie(ws2, thp1[i], thp2[i]) for i in range(2)]
        log = [q_d, qd_d, s1.z1, s1.z2, z3, s1.P_Ld, s1.P_Lda, mode, Q1M, Q2M, Q_off,
               *th, *thp, cmd.clip, geo["x_err"], e_off, PLd_dot]
        return list(cmd.v), c_next, log


class ConventionalArcController(_ArcBase):
    """ARC of the same structure on a four-way valve with linked orifices (one command).

    Step 1 and Step 2 as the ``offside`` design with both chambers measured; the net flow
    demand is met by one spool opening (see
    :func:`pvtool.control.inverse_map.conventional_command`). There is no off-side
    regulator: ``Q_off`` logs the linked rod-side flow, ``thp1, thp2`` the model's beta
    and 0, and ``mode`` is T1 when extending, T4 (P_Lda > 0) or T5 when retracting.
    Controller state: th1..th6.
    """

    name = "conventional"
    plant_kind = "conventional"
    state_names = _TH

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        th, _ = initial_estimates(self._params.model, self._params.gains, y0)
        return np.array(th)

    def step(self, t, y, c, w, P: ArcParams):
        M, g = P.model, P.gains
        A1, A2 = M.cylinder.A1, M.cylinder.A2
        q, qd, P1, P2 = y[0], y[1], y[2], y[3]
        q_d, qd_d, qdd_d, qddd_d = w[0], w[1], w[2], w[3]
        geo = self._geometry(y, w, P)
        V1, V2 = geo["V1"], geo["V2"]
        th = [c[i] for i in range(6)]
        lo, hi, _, _ = estimate_bounds(M, g)
        s1 = step1(q, qd, q_d, qd_d, qdd_d, th, M, g)
        grad = desired_load_force_gradient(q, qd, q_d, qd_d, qdd_d, th, M, g)
        terms = pressure_terms(V1, V2, M)
        s2 = step2(s1, grad, q, qd, qd_d, qdd_d, qddd_d, P1 * A1 - P2 * A2, terms, th, M, g)
        cmd = conventional_command(s2.N, terms.c1, terms.c2, P1, P2, M)
        th_next = project_step(th, g.G, adaptation_function(s1, s2, g), P.dt, lo, hi)
        ie = ops.if_else
        mode = ie(cmd.extend, T1 + 0.0 * q, ie(s1.P_Lda > 0, T4 + 0.0 * q, T5 + 0.0 * q))
        log = [q_d, qd_d, s1.z1, s1.z2, s2.z3, s1.P_Ld, s1.P_Lda, mode, cmd.Q1, cmd.Q2,
               cmd.Q2, *th, M.fluid.beta + 0.0 * q, 0.0 * q, cmd.clip, geo["x_err"],
               0.0 * q, s2.PLd_dot]
        return [cmd.u], th_next, log


def build_arc_controller(name: str, model: Rig, trajectory: TrajectorySpec,
                         gains: ArcGains | None = None,
                         thresholds: ModeThresholds | None = None,
                         dt: float = 1.0e-3) -> Controller:
    """ARC controller by name: ``offside``, ``constp0`` or ``conventional``.

    Parameters
    ----------
    name : one of :data:`ARC_CONTROLLERS`
    model : the controller's model of the rig (flow maps, areas, arm, beta)
    trajectory : desired motion
    gains : :class:`ArcGains` (default: the paper's gains, see its docstring)
    thresholds : :class:`ModeThresholds` of the mode selection (programmable valve)
    dt : control period, s
    """
    if name == "conventional":
        return ConventionalArcController(model, trajectory, gains, thresholds, dt)
    if name in ("offside", "constp0"):
        return ProgrammableArcController(model, trajectory, gains, thresholds, dt,
                                         variant=name)
    raise InputError(f"unknown ARC controller {name!r}; choose one of "
                     f"{', '.join(ARC_CONTROLLERS)}")

"""The three ARC controllers compared in the paper, as engine controllers.

* ``offside`` (this paper): working-mode selection, off-side pressure regulator, ARC
  motion controller using the measured off-side pressure and the regulator's flow in
  Eqs. (19) and (22), pressure-compensated inverse mapping to v1..v5.
* ``constp0`` (the authors' earlier design): the same, but the motion controller takes
  the off-side pressure as the constant P0 (PL built with P0, the off-side chamber's
  terms dropped from Eq. (19)); the off-side regulator still runs.
* ``conventional``: a four-way valve with linked orifices (one spool command) under an
  ARC of the same structure; the spool opening comes from the net flow demand through
  the conventional valve's inverse map (:func:`pvtool.control.inverse_map.conventional_command`).

The two programmable-valve designs are one class, :class:`ProgrammableArcController`,
told apart by an :class:`OffsidePolicy` (:data:`MEASURED_OFFSIDE`, :data:`CONSTANT_P0`).
Both ARC classes start a period the same way (:func:`arc_period`). The controllers are
selected by name in :mod:`pvtool.control.registry`.

Every controller logs (besides extras) ``q_d, qd_d, z1, z2, z3, P_Ld, P_Lda, mode, Q1M,
Q2M, Q_off, th1..th6, thp1, thp2, clip`` -- see :data:`LOG_NAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pvtool.control.arc import (
    ArcGains,
    ArcParams,
    Desired,
    LoadModel,
    Measured,
    Step1,
    Step2,
    adaptation_function,
    desired_load_force_gradient,
    estimate_bounds,
    initial_estimates,
    pressure_terms,
    step1,
    step2,
)
from pvtool.control.base import Controller
from pvtool.control.inverse_map import ValveAids, conventional_command, programmable_commands
from pvtool.control.modes import (
    R3,
    T1,
    T4,
    T5,
    WORKING_P2,
    ModeInputs,
    ModeThresholds,
    is_mode,
    select_mode,
)
from pvtool.control.projection import project_step
from pvtool.control.regulator import (
    RegulatorGains,
    RegulatorInput,
    RegulatorOutput,
    adapt,
    offside_p1,
    offside_p2,
)
from pvtool.control.trajectory import TrajectorySpec, evaluate
from pvtool.model import ops
from pvtool.model.arm import load_force
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.params import Rig
from pvtool.model.plant import prepare_rig

__all__ = [
    "CONSTANT_P0",
    "LOG_NAMES",
    "MEASURED_OFFSIDE",
    "ArcGains",
    "ArcParams",
    "ArcPeriod",
    "ConventionalArcController",
    "OffsidePolicy",
    "ProgrammableArcController",
    "arc_period",
    "chamber_load",
]

#: Signals logged by every ARC controller (SI units; mode is the id 1..8).
LOG_NAMES = (
    "q_d", "qd_d", "z1", "z2", "z3", "P_Ld", "P_Lda", "mode", "Q1M", "Q2M", "Q_off",
    "th1", "th2", "th3", "th4", "th5", "th6", "thp1", "thp2", "clip",
    "x_err", "e_off", "PLd_dot",
)

_EXO = ("q_d", "qd_d", "qdd_d", "qddd_d")
_TH = ("th1", "th2", "th3", "th4", "th5", "th6")


def chamber_load(P1: Any, P2: Any, V1: Any, V2: Any, model: Rig, head: bool = True,
                 rod: bool = True) -> LoadModel:
    """The :class:`~pvtool.control.arc.LoadModel` of Step 2 from the pressures the
    controller takes for the chambers.

    Parameters
    ----------
    P1, P2 : head and rod chamber pressures (Pa), measured or the set pressure P0
    V1, V2 : chamber volumes (m^3)
    model : the controller's rig (areas)
    head, rod : which chambers' terms Eq. (19) keeps (:func:`pressure_terms`)

    Returns
    -------
    LoadModel
        PL = P1 A1 - P2 A2 (N) and the Eq. (19) coefficients.
    """
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    return LoadModel(load_force(P1, P2, A1, A2),
                     pressure_terms(V1, V2, model, head=head, rod=rod))


@dataclass(frozen=True)
class OffsidePolicy:
    """How the motion controller of the programmable valve treats the off-side chamber.

    Parameters
    ----------
    name : str
        Name of the controller built with this policy (``offside``, ``constp0``).
    measured : bool
        True: the load force is built with the measured off-side pressure and Eq. (19)
        keeps both chambers' terms (this paper's design). False: the off-side pressure
        is taken as the constant P0 and the off-side chamber's terms are dropped from
        Eq. (19) (the authors' earlier design).
    """

    name: str
    measured: bool

    def load_model(self, working: int, m: Measured, V1: Any, V2: Any, P0: Any,
                   model: Rig) -> LoadModel:
        """Load force and Eq. (19) coefficients for Step 2 with one working chamber.

        Parameters
        ----------
        working : 1 (head chamber works, off-side P2) or 2 (rod chamber, off-side P1)
        m : measurements (pressures in Pa)
        V1, V2 : chamber volumes (m^3)
        P0 : off-side set pressure (Pa)
        model : the controller's rig

        Returns
        -------
        LoadModel
            PL (N) and the coefficients of Eq. (19).
        """
        if working == 1:
            P2 = m.P2 if self.measured else P0
            return chamber_load(m.P1, P2, V1, V2, model, head=True, rod=self.measured)
        P1 = m.P1 if self.measured else P0
        return chamber_load(P1, m.P2, V1, V2, model, head=self.measured, rod=True)


#: This paper's design: the measured off-side pressure in Eqs. (19) and (22).
MEASURED_OFFSIDE = OffsidePolicy("offside", measured=True)
#: The authors' earlier design: the off-side pressure taken as the constant P0.
CONSTANT_P0 = OffsidePolicy("constp0", measured=False)


@dataclass(frozen=True)
class ArcPeriod:
    """What both ARC controllers compute first in a control period.

    Attributes
    ----------
    m, d : measurements and desired motion
    xp : x'(q) (m/rad); V1, V2 : chamber volumes (m^3)
    x_err : cylinder position error x_L(q) - x_L(q_d) (m)
    xd_vel : desired cylinder velocity x'(q_d) qd_d (m/s)
    th : estimates th1..th6
    lo, hi : bounds of th1..th6; plo, phi : bounds of the regulators' [thb, thQ]
    s1 : Step 1; grad : the P_Ld gradient (:func:`desired_load_force_gradient`)
    """

    m: Measured
    d: Desired
    xp: Any
    V1: Any
    V2: Any
    x_err: Any
    xd_vel: Any
    th: list[Any]
    lo: list[Any]
    hi: list[Any]
    plo: list[Any]
    phi: list[Any]
    s1: Step1
    grad: list[Any]

    def log(self) -> dict[str, Any]:
        """The log entries every ARC controller shares."""
        return {"q_d": self.d.q_d, "qd_d": self.d.qd_d, "z1": self.s1.z1, "z2": self.s1.z2,
                "P_Ld": self.s1.P_Ld, "P_Lda": self.s1.P_Lda,
                **dict(zip(_TH, self.th, strict=True)), "x_err": self.x_err}


def arc_period(y: Any, w: Any, th: list[Any], P: ArcParams) -> ArcPeriod:
    """Shared start of an ARC control period (both ARC controllers).

    Parameters
    ----------
    y : measurements ``[q, qd, P1, P2]`` (rad, rad/s, Pa, Pa)
    w : desired motion ``[q_d, qd_d, qdd_d, qddd_d]`` (rad, rad/s, rad/s^2, rad/s^3)
    th : estimates th1..th6 (from the controller state)
    P : the controller's (prepared) parameters

    Returns
    -------
    ArcPeriod
        Geometry, bounds, Step 1 and the P_Ld gradient of this period.
    """
    M, g = P.model, P.gains
    m, d = Measured.from_vector(y), Desired.from_vector(w)
    x_L = cylinder_position(m.q, M.geometry)
    V1, V2 = chamber_volumes(x_L, M.cylinder)
    x_err = x_L - cylinder_position(d.q_d, M.geometry)
    xd_vel = lever_arm(d.q_d, M.geometry) * d.qd_d
    lo, hi, plo, phi_ = estimate_bounds(M, g)
    s1 = step1(m, d, th, M, g)
    grad = desired_load_force_gradient(m, d, th, M, g)
    return ArcPeriod(m, d, lever_arm(m.q, M.geometry), V1, V2, x_err, xd_vel, th, lo, hi,
                     plo, phi_, s1, grad)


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


@dataclass(frozen=True)
class _Side:
    """One working side of the programmable valve: Step 2, the off-side regulator and
    the flows (m^3/s) asked for, ``Q_work`` of the working and ``Q_off`` of the off-side
    chamber."""

    s2: Step2
    reg: RegulatorOutput
    Q_work: Any
    Q_off: Any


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
    policy : :class:`OffsidePolicy` (default :data:`MEASURED_OFFSIDE`); its name is the
        controller's
    """

    plant_kind = "programmable"
    state_names = ("mode", *_TH, "thb2", "thQ2", "thb1", "thQ1")

    def __init__(self, model: Rig, trajectory: TrajectorySpec, gains: ArcGains | None = None,
                 thresholds: ModeThresholds | None = None, dt: float = 1.0e-3,
                 policy: OffsidePolicy = MEASURED_OFFSIDE) -> None:
        super().__init__(model, trajectory, gains, thresholds, dt)
        self.policy = policy
        self.name = policy.name

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        th, thp = initial_estimates(self._params.model, self._params.gains, y0)
        return np.array([float(R3), *th, *thp, *thp])

    def _sides(self, k: ArcPeriod, c: Any, P: ArcParams) -> tuple[_Side, _Side]:
        """Working side P1 (off-side P2, Eq. (22) solved for Q1M) and working side P2
        (off-side P1, solved for Q2M)."""
        M, g, m = P.model, P.gains, k.m
        A1, A2 = M.cylinder.A1, M.cylinder.A2
        rg = RegulatorGains(g.kp, k.lo[3], g.P0)
        r2 = offside_p2(RegulatorInput(m.P2, k.V2, A2, m.qd, k.xp, [c[7], c[8]]), rg)
        r1 = offside_p1(RegulatorInput(m.P1, k.V1, A1, m.qd, k.xp, [c[9], c[10]]), rg)
        load_a = self.policy.load_model(1, m, k.V1, k.V2, g.P0, M)
        s2a = step2(k.s1, k.grad, m, k.d, load_a, k.th, M, g)
        Q1M_a = (s2a.N - load_a.terms.c2 * r2.Q) / load_a.terms.c1
        load_b = self.policy.load_model(2, m, k.V1, k.V2, g.P0, M)
        s2b = step2(k.s1, k.grad, m, k.d, load_b, k.th, M, g)
        Q2M_b = (s2b.N - load_b.terms.c1 * r1.Q) / load_b.terms.c2
        return _Side(s2a, r2, Q1M_a, r2.Q), _Side(s2b, r1, Q2M_b, r1.Q)

    def step(self, t, y, c, w, P: ArcParams):
        M, g = P.model, P.gains
        k = arc_period(y, w, [c[1 + i] for i in range(6)], P)
        m, s1 = k.m, k.s1
        thp2, thp1 = [c[7], c[8]], [c[9], c[10]]
        a, b = self._sides(k, c, P)
        mode = select_mode(c[0], ModeInputs(k.xd_vel, s1.P_Lda, m.P1, m.P2, k.x_err,
                                            x_vel=k.xp * m.qd, Q1M=a.Q_work), P.thresholds)
        ws2 = is_mode(mode, WORKING_P2)
        active = mode != R3
        ws1 = ops.if_else(ws2, 0.0, ops.if_else(active, 1.0, 0.0))

        ie = ops.if_else
        zero = 0.0 * m.q
        Q1M = ie(active, ie(ws2, b.Q_off, a.Q_work), zero)
        Q2M = ie(active, ie(ws2, b.Q_work, a.Q_off), zero)
        cmd = programmable_commands(mode, Q1M, Q2M, m.P1, m.P2, M,
                                    ValveAids(g.makeup[0], g.makeup[1], g.v_ready))

        tau_a = adaptation_function(s1, a.s2, g)
        tau_b = adaptation_function(s1, b.s2, g)
        tau = [ie(ws2, tb, ta) for ta, tb in zip(tau_a, tau_b, strict=True)]
        dt_on = P.dt * ie(active, 1.0, 0.0)
        th_next = project_step(k.th, g.G, tau, dt_on, k.lo, k.hi)
        thp2_next = adapt(thp2, a.reg, g.Gp, P.dt * ws1, k.plo, k.phi)
        thp1_next = adapt(thp1, b.reg, g.Gp, P.dt * ie(ws2, 1.0, 0.0), k.plo, k.phi)
        c_next = [mode, *th_next, *thp2_next, *thp1_next]

        log = {**k.log(), "z3": ie(ws2, b.s2.z3, a.s2.z3), "mode": mode, "Q1M": Q1M,
               "Q2M": Q2M, "Q_off": ie(active, ie(ws2, b.Q_off, a.Q_off), zero),
               "thp1": ie(ws2, thp1[0], thp2[0]), "thp2": ie(ws2, thp1[1], thp2[1]),
               "clip": cmd.clip, "e_off": ie(ws2, b.reg.e, a.reg.e),
               "PLd_dot": ie(ws2, b.s2.PLd_dot, a.s2.PLd_dot)}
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
        k = arc_period(y, w, [c[i] for i in range(6)], P)
        m, s1 = k.m, k.s1
        load = chamber_load(m.P1, m.P2, k.V1, k.V2, M)
        s2 = step2(s1, k.grad, m, k.d, load, k.th, M, g)
        cmd = conventional_command(s2.N, load.terms.c1, load.terms.c2, m.P1, m.P2, M)
        th_next = project_step(k.th, g.G, adaptation_function(s1, s2, g), P.dt, k.lo, k.hi)
        ie = ops.if_else
        q = m.q
        mode = ie(cmd.extend, T1 + 0.0 * q, ie(s1.P_Lda > 0, T4 + 0.0 * q, T5 + 0.0 * q))
        log = {**k.log(), "z3": s2.z3, "mode": mode, "Q1M": cmd.Q1, "Q2M": cmd.Q2,
               "Q_off": cmd.Q2, "thp1": M.fluid.beta + 0.0 * q, "thp2": 0.0 * q,
               "clip": cmd.clip, "e_off": 0.0 * q, "PLd_dot": s2.PLd_dot}
        return [cmd.u], th_next, log

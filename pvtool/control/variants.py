"""The three ARC controllers compared in the paper, as engine controllers.

* ``offside`` (this paper): working-mode selection, off-side pressure regulator, ARC
  motion controller using the measured off-side pressure and the regulator's flow in
  Eqs. (19) and (22), pressure-compensated inverse mapping to v1..v5.
* ``offside-regen``: ``offside`` with the regenerative raise T6 in its mode table
  (:mod:`pvtool.control.regen`).
* ``constp0`` (the authors' earlier design): the same, but the motion controller takes
  the off-side pressure as the constant P0 (PL built with P0, the off-side chamber's
  terms dropped from Eq. (19)); the off-side regulator still runs.
* ``conventional``: a four-way valve with linked orifices (one spool command) under an
  ARC of the same structure; the spool opening comes from the net flow demand through
  the conventional valve's inverse map (:func:`pvtool.control.spool_map.conventional_command`).

The two programmable-valve designs are one class, :class:`ProgrammableArcController`,
told apart by an :class:`OffsidePolicy` (:data:`MEASURED_OFFSIDE`, :data:`REGEN_OFFSIDE`,
:data:`CONSTANT_P0`).
Both ARC classes start a period the same way (:func:`arc_period`). The controllers are
selected by name in :mod:`pvtool.control.registry`.

Every controller logs (besides extras) ``q_d, qd_d, z1, z2, z3, P_Ld, P_Lda, mode, Q1M,
Q2M, Q_off, th1..th6, thp1, thp2, clip`` -- see :data:`LOG_NAMES`. Both send the pump a
pressure command after their valve commands (:mod:`pvtool.control.pump_command`) and log
the load force a pump lag ahead ``F_ahead`` (N) and the pump pressure the law asks for,
``P_need`` (Pa).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pvtool.control.arc import (
    LoadModel,
    Step2,
    acceleration_observer,
    adaptation_function,
    calculable_acceleration,
    step2,
    with_theta_rate,
)
from pvtool.control.arc_period import (
    CONSTANT_P0,
    MEASURED_OFFSIDE,
    REGEN_OFFSIDE,
    ArcPeriod,
    OffsidePolicy,
    adapt_estimates,
    arc_period,
    chamber_load,
    estimate_rate,
)
from pvtool.control.base import Controller
from pvtool.control.estimates import adaptation_rates, initial_estimates
from pvtool.control.inverse_map import (
    ValveCommands,
    ValveLevel,
    command_for_gain,
    programmable_commands,
    with_supply_pressure,
)
from pvtool.control.modes import (
    R3,
    T1,
    T4,
    T5,
    T6,
    TRACKING,
    WORKING_P2,
    ModeInputs,
    is_mode,
    select_mode,
)
from pvtool.control.pump_command import four_way_pump_command, programmable_pump_command
from pvtool.control.regen import regen_conditions, regen_regulator, rod_drained
from pvtool.control.regulator import (
    RegulatorGains,
    RegulatorInput,
    RegulatorOutput,
    adapt,
    offside_p1,
    offside_p2,
)
from pvtool.control.settings import ArcParams, ControllerSettings
from pvtool.control.spool_map import conventional_command
from pvtool.control.trajectory import TrajectorySpec, evaluate
from pvtool.control.valve_observer import clip_commands, flow_lead, valve_lag, valve_step
from pvtool.model import ops
from pvtool.model.chambers import chamber_flows, pressure_rates
from pvtool.model.params import Rig
from pvtool.model.plant import prepare_rig
from pvtool.model.valves import full_open_gain, programmable_valve_flows

__all__ = [
    "CONSTANT_P0",
    "LOG_NAMES",
    "MEASURED_OFFSIDE",
    "REGEN_OFFSIDE",
    "ArcPeriod",
    "ConventionalArcController",
    "OffsidePolicy",
    "ProgrammableArcController",
    "arc_period",
    "chamber_load",
]

#: Signals logged by every ARC controller (SI units; mode is the id 1..9).
LOG_NAMES = (
    "q_d", "qd_d", "z1", "z2", "z3", "P_Ld", "P_Lda", "mode", "Q1M", "Q2M", "Q_off",
    "th1", "th2", "th3", "th4", "th5", "th6", "thp1", "thp2", "clip",
    "x_err", "e_off", "PLd_dot", "boost", "F_ahead", "P_need",
)

_EXO = ("q_d", "qd_d", "qdd_d", "qddd_d")
_TH = ("th1", "th2", "th3", "th4", "th5", "th6")


class _ArcBase(Controller):
    """Shared parts: parameters, trajectory samples, estimate state."""

    exo_names = _EXO
    log_names = LOG_NAMES

    def __init__(self, model: Rig, trajectory: TrajectorySpec,
                 settings: ControllerSettings | None = None, dt: float = 1.0e-3) -> None:
        self.trajectory = trajectory
        self._params = ArcParams(model, settings or ControllerSettings(), float(dt))

    @property
    def params(self) -> ArcParams:
        return self._params

    def exogenous(self, t: np.ndarray) -> np.ndarray:
        s = evaluate(self.trajectory, t)
        return np.vstack([s.q_d, s.qd_d, s.qdd_d, s.qddd_d])

    def structure_key(self) -> str:
        return f"{super().structure_key()}:{self.name}"

    def prepare(self, P: ArcParams) -> ArcParams:
        """The controller's model with its valve maps and inverses precomputed, and the
        valve dynamics over a period and over the lag horizon as linear maps."""
        dyn = P.model.valve_dynamics
        ahead = P.settings.valve_level.lead * valve_lag(dyn, P.dt)
        steps = (valve_step(dyn, P.dt), valve_step(dyn, ahead))
        return replace(P, model=prepare_rig(P.model), valve_steps=steps)

    @staticmethod
    def measured_supply(P: ArcParams, y: Any) -> ArcParams:
        """``P`` with the measured supply pressure ``y[4]`` (Pa) in the model's supply."""
        return replace(P, model=with_supply_pressure(P.model, y[4]))


@dataclass(frozen=True)
class _Side:
    """One working side of the programmable valve: Step 2, the off-side regulator, the
    load model and the flows (m^3/s) asked for, ``Q_work`` of the working and ``Q_off``
    of the off-side chamber; ``head`` is True when the head chamber works."""

    s2: Step2
    reg: RegulatorOutput
    load: LoadModel
    head: bool

    @classmethod
    def working_head(cls, s2: Step2, reg: RegulatorOutput, load: LoadModel) -> _Side:
        """Working side P1, off-side P2 (regulator ``reg``)."""
        return cls(s2, reg, load, True)

    @classmethod
    def working_rod(cls, s2: Step2, reg: RegulatorOutput, load: LoadModel) -> _Side:
        """Working side P2, off-side P1 (regulator ``reg``)."""
        return cls(s2, reg, load, False)

    @property
    def Q_off(self) -> Any:
        """The off-side regulator's flow."""
        return self.reg.Q

    @property
    def Q_work(self) -> Any:
        """The working chamber's flow from the net flow demand, Eq. (22):
        Q1M = (N - c2 Q2M) / c1, or Q2M = (N - c1 Q1M) / c2."""
        t = self.load.terms
        if self.head:
            return (self.s2.N - t.c2 * self.reg.Q) / t.c1
        return (self.s2.N - t.c1 * self.reg.Q) / t.c2

    def with_rate(self, rate: tuple[list[Any], list[Any]], th4: Any) -> _Side:
        """This side with the estimates' rate in Step 2 (:func:`with_theta_rate`)."""
        dPLd_dth, th_rate = rate
        return replace(self, s2=with_theta_rate(self.s2, dPLd_dth, th_rate, th4))


class ProgrammableArcController(_ArcBase):
    """ARC coordinate controller of the programmable valve (``offside``, ``offside-regen``
    or ``constp0``).

    Controller state: ``mode`` (id of the previous period), th1..th6, the P2 regulator's
    [beta, beta Q~2] (``thb2, thQ2``) and the P1 regulator's (``thb1, thQ1``). Logs
    ``thp1, thp2`` are the active regulator's [beta, beta Q~] estimates, ``Q_off`` its
    flow, ``e_off`` its pressure error (Pa); in R3 the P2 regulator's values are logged
    and ``Q1M = Q2M = Q_off = 0``.

    Parameters
    ----------
    model : the controller's model of the rig
    trajectory : desired motion
    settings : :class:`~pvtool.control.settings.ControllerSettings` (default: the
        defaults of its parts)
    dt : control period (s); must equal the engine's
    policy : :class:`OffsidePolicy` (default :data:`MEASURED_OFFSIDE`); its name is the
        controller's
    """

    plant_kind = "programmable"
    state_names = ("mode", *_TH, "thb2", "thQ2", "thb1", "thQ1",
                   *(f"xe{i}" for i in range(1, 6)), *(f"xde{i}" for i in range(1, 6)),
                   "age", "eI2", "eI1", "F_sel", "xi", "qd_f")

    def __init__(self, model: Rig, trajectory: TrajectorySpec,
                 settings: ControllerSettings | None = None, dt: float = 1.0e-3,
                 policy: OffsidePolicy = MEASURED_OFFSIDE) -> None:
        super().__init__(model, trajectory, settings, dt)
        self.policy = policy
        self.name = policy.name

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        th, thp = initial_estimates(self._params.model, self._params.settings.arc, y0)
        # the valves closed and at rest (as the plant starts)
        # the load the mode selection sees starts at the load held at rest
        F0 = float(y0[2]) * self._params.model.cylinder.A1 \
            - float(y0[3]) * self._params.model.cylinder.A2
        return np.array([float(R3), *th, *thp, *thp, *([0.0] * 10), 0.0, 0.0, 0.0, F0, 0.0,
                         float(y0[1])])

    def _sides(self, k: ArcPeriod, c: Any, P: ArcParams, qdd_dist: Any
               ) -> tuple[_Side, _Side]:
        """Working side P1 (off-side P2, Eq. (22) solved for Q1M) and working side P2
        (off-side P1, solved for Q2M)."""
        M, g, reg, m = P.model, P.settings.arc, P.settings.regulator, k.m
        A1, A2 = M.cylinder.A1, M.cylinder.A2
        rg = RegulatorGains(reg.kp, k.lo[3], reg.P0, reg.ki)
        r2 = offside_p2(RegulatorInput(m.P2, k.V2, A2, m.qd, k.xp, [c[7], c[8]], c[22]), rg)
        r1 = offside_p1(RegulatorInput(m.P1, k.V1, A1, m.qd, k.xp, [c[9], c[10]], c[23]), rg)
        load_a = self.policy.load_model(1, m, k.V1, k.V2, reg.P0, M)
        load_b = self.policy.load_model(2, m, k.V1, k.V2, reg.P0, M)
        md = replace(m, qdd_dist=qdd_dist)
        s2a = step2(k.s1, k.grad, md, k.d, load_a, k.th, M, g)
        s2b = step2(k.s1, k.grad, md, k.d, load_b, k.th, M, g)
        return (_Side.working_head(s2a, r2, load_a), _Side.working_rod(s2b, r1, load_b))

    def step(self, t, y, c, w, P: ArcParams):
        P = self.measured_supply(P, y)
        st = P.settings
        k = arc_period(y, w, [c[1 + i] for i in range(6)], P)
        m, s1 = k.m, k.s1
        thp2, thp1 = [c[7], c[8]], [c[9], c[10]]
        d_acc, xi_next = _missed_acceleration(k, c[25], P)
        # the boom's acceleration from its measured velocity alone, for the rest test
        # (the model's would see the pressures of a boom friction holds)
        tau_a = ops.fmax(P.settings.arc.accel_observer, P.dt)
        accel = (m.qd - c[26]) / tau_a
        # the missed acceleration only while tracking (see ArcGains.accel_observer)
        a, b = self._sides(k, c, P, d_acc * ops.if_else(is_mode(c[0], TRACKING), 1.0, 0.0))
        w_ld = st.modes.load_sign_robust
        load = (1.0 - w_ld) * s1.P_Lda + w_ld * s1.P_Ld
        tau_f = st.modes.load_filter
        load = c[24] + P.dt / (tau_f + P.dt) * (load - c[24])  # low-pass, see ModeThresholds
        regen = self._raise_choice(k, P)
        mode = select_mode(c[0], ModeInputs(k.xd_vel, load, m.P1, m.P2, k.x_err,
                                            x_vel=k.xp * m.qd, age=c[21],
                                            accel=accel, regen_enter=regen[0],
                                            regen_stay=regen[1],
                                            drained=self._drained(m, P)),
                           st.modes)
        ws2 = is_mode(mode, WORKING_P2)
        active = mode != R3
        ie = ops.if_else

        tau_a = adaptation_function(s1, a.s2, st.arc)
        tau_b = adaptation_function(s1, b.s2, st.arc)
        tau = [ie(ws2, tb, ta) for ta, tb in zip(tau_a, tau_b, strict=True)]
        th_next = adapt_estimates(k, tau, P.dt * ie(active, 1.0, 0.0), P)
        a, b = (side.with_rate(estimate_rate(k, th_next, P), ops.fmax(k.th[3], k.lo[3]))
                for side in (a, b))
        r2 = a.reg  # the P2 regulator held at P0, whose integral runs below
        a = self._head_side(a, mode, k, c, P)
        zero = 0.0 * m.q
        Q1M = ie(active, ie(ws2, b.Q_off, a.Q_work), zero)
        Q2M = ie(active, ie(ws2, b.Q_work, a.Q_off), zero)
        cmd, valves_next = self._valve_level(mode, Q1M, Q2M, k, c, P)
        thp2_next, thp1_next, eI2, eI1 = self._offside_integrals(mode, c, r2, b.reg,
                                                                 cmd, k, P)
        c_next = [mode, *th_next, *thp2_next, *thp1_next, *valves_next,
                  ops.if_else(mode == c[0], c[21] + P.dt, P.dt), eI2, eI1, load, xi_next,
                  c[26] + P.dt * accel]
        log = {**k.log(), "z3": ie(ws2, b.s2.z3, a.s2.z3), "mode": mode, "Q1M": Q1M,
               "Q2M": Q2M, "Q_off": ie(active, ie(ws2, b.Q_off, a.Q_off), zero),
               "thp1": ie(ws2, thp1[0], thp2[0]), "thp2": ie(ws2, thp1[1], thp2[1]),
               "clip": cmd.clip, "e_off": ie(ws2, b.reg.e, a.reg.e),
               "PLd_dot": ie(ws2, b.s2.PLd_dot, a.s2.PLd_dot), "boost": cmd.boost}
        pump = programmable_pump_command(mode, k.d, k.th, k.s1, P)
        log.update(F_ahead=pump.F, P_need=pump.P_need)
        return [*cmd.v, pump.P_cmd], c_next, log

    def _head_side(self, a: _Side, mode: Any, k: ArcPeriod, c: Any, P: ArcParams) -> _Side:
        """The working side P1 of this period: ``a`` (off-side P2 at P0), with T6's
        regulator (:func:`~pvtool.control.regen.regen_regulator`) in T6 for a table that
        has it, so that the flows and logs need no T6 case and the paper's controllers
        carry none of it."""
        if not self.policy.regen:
            return a
        r6, r2, t6 = regen_regulator(k, [c[7], c[8]], P), a.reg, mode == T6
        reg = RegulatorOutput(ops.if_else(t6, r6.Q, r2.Q), ops.if_else(t6, r6.Qa, r2.Qa),
                              ops.if_else(t6, r6.e, r2.e),
                              tuple(ops.if_else(t6, x6, x)
                                    for x6, x in zip(r6.phi, r2.phi, strict=True)))
        return replace(a, reg=reg)

    def _drained(self, m: Any, P: ArcParams) -> Any:
        """:func:`~pvtool.control.regen.rod_drained`; always true for the paper's
        table (its R3 is unchanged)."""
        return rod_drained(m, P) if self.policy.regen else True

    def _raise_choice(self, k: ArcPeriod, P: ArcParams) -> tuple[Any, Any]:
        """:func:`~pvtool.control.regen.regen_conditions`; never for a policy without
        regeneration."""
        return regen_conditions(k, P) if self.policy.regen else (False, False)

    @staticmethod
    def _offside_integrals(mode: Any, c: Any, r2: RegulatorOutput, r1: RegulatorOutput,
                           cmd: ValveCommands, k: ArcPeriod, P: ArcParams) -> tuple:
        """The off-side regulators' next estimates [thb, thQ] (P2's, P1's) and integrals
        of their pressure errors (Pa s, P2's, P1's).

        Both run only in a tracking mode on the regulator of that mode's off-side held at
        P0 (not in T6, whose set pressure moves with the head pressure), and
        only while the off-side's outlet (v5 for P2, v1 for P1) can act on the error: not
        fully open (at its table's last knot) with the pressure above P0, not shut with it
        below, and only while the error is within ``ki_band`` (conditional integration;
        in a hold, with the outlet at a bound, or in a switch's transient, an integral on
        the error only winds up). The integral restarts at each mode change: a mode is a
        new valve path with its own flow error.
        """
        ie, V = ops.if_else, P.model.valves
        ws2 = ie(is_mode(mode, WORKING_P2), 1.0, 0.0)
        tracking = ie(is_mode(mode, TRACKING), 1.0, 0.0) * ie(mode == T6, 0.0, 1.0)

        band = P.settings.regulator.ki_band

        def can_act(e: Any, i: int) -> Any:
            full = command_for_gain(full_open_gain(V[i]), V[i])  # the table's last knot
            return ie(ops.fabs(e) < band, 1.0, 0.0) * ie(
                e > 0.0, ie(cmd.v[i] < full - 1e-6, 1.0, 0.0),
                ie(cmd.v[i] > V[i].deadband, 1.0, 0.0))

        on2 = P.dt * tracking * (1.0 - ws2) * can_act(r2.e, 4)
        on1 = P.dt * tracking * ws2 * can_act(r1.e, 0)
        Gp = adaptation_rates(P.settings.regulator.gamma_p, k.plo, k.phi)
        same = ie(mode == c[0], 1.0, 0.0)
        return (adapt([c[7], c[8]], r2, Gp, on2, k.plo, k.phi),
                adapt([c[9], c[10]], r1, Gp, on1, k.plo, k.phi),
                same * (c[22] + on2 * r2.e), same * (c[23] + on1 * r1.e))

    def _valve_level(self, mode: Any, Q1M: Any, Q2M: Any, k: ArcPeriod, c: Any,
                     P: ArcParams) -> tuple[ValveCommands, list[Any]]:
        """Commands for the requested flows (with the lead on the valve lag) and the
        estimated valve states of the next period (:mod:`~pvtool.control.valve_observer`)."""
        M, vl = P.model, P.settings.valve_level
        x_est, xd_est = [c[11 + i] for i in range(5)], [c[16 + i] for i in range(5)]
        tau = vl.lead * valve_lag(M.valve_dynamics, P.dt)
        lead1, lead2 = flow_lead(M.cylinder.A1, M.cylinder.A2, k.xp, k.s1.qdd_r, tau)
        on = ops.if_else(mode != R3, 1.0, 0.0)
        level = ValveLevel(tuple(x_est), tuple(xd_est), tau,
                           vl.predict_dP * head_pressure_rate(k, x_est, M), vl.v_ready,
                           P.valve_steps[1], P.settings.regulator.P0,
                           P.settings.regulator.dP_regen, self.policy.regen)
        cmd = programmable_commands(mode, Q1M + on * lead1, Q2M + on * lead2, k.m.P1, k.m.P2,
                                    M, level, P.ls)
        v = clip_commands(cmd.v, [v.v_min for v in M.valves], [v.v_max for v in M.valves])
        nxt = [P.valve_steps[0].apply(x, xd, vi) for x, xd, vi in zip(x_est, xd_est, v,
                                                                       strict=True)]
        return cmd, [*(n[0] for n in nxt), *(n[1] for n in nxt)]


def _missed_acceleration(k: ArcPeriod, xi: Any, P: ArcParams) -> tuple[Any, Any]:
    """The acceleration the model misses (rad/s^2) and the observer's next state
    (:func:`~pvtool.control.arc.acceleration_observer`), with the measured load force."""
    A1, A2 = P.model.cylinder.A1, P.model.cylinder.A2
    m = k.m
    qdd_hat = calculable_acceleration(m.q, m.qd, m.P1 * A1 - m.P2 * A2, k.th, P.model,
                                      P.settings.arc)
    return acceleration_observer(xi, m.qd, qdd_hat, P.settings.arc.accel_observer, P.dt)


def head_pressure_rate(k: ArcPeriod, x_est: list[Any], M: Rig) -> Any:
    """dP1/dt (Pa/s) the controller's model predicts, Eqs. (3)-(4), with the valve flows
    at the estimated openings and the measured pressures and motion: the rate of the
    cross-port drop P1 - P0 that T3/R1 plan with (the rod chamber held at P0)."""
    Qv = programmable_valve_flows(k.m.P1, k.m.P2, M.supply.Ps, M.supply.Pt, x_est,
                                  M.valves, M.dPt)
    Q1, Q2 = chamber_flows(Qv)
    dP1, _ = pressure_rates(Q1, Q2, k.V1, k.V2, M.cylinder, M.fluid.beta, k.xp, k.m.qd)
    return dP1


class ConventionalArcController(_ArcBase):
    """ARC of the same structure on a four-way valve with linked orifices (one command).

    Step 1 and Step 2 as the ``offside`` design with both chambers measured; the net flow
    demand is met by one spool opening (see
    :func:`pvtool.control.spool_map.conventional_command`). There is no off-side
    regulator: ``Q_off`` logs the linked rod-side flow, ``thp1, thp2`` the model's beta
    and 0, and ``mode`` is T1 when extending, T4 (P_Lda > 0) or T5 when retracting.
    Controller state: th1..th6.
    """

    name = "conventional"
    plant_kind = "conventional"
    state_names = (*_TH, "xi")

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        th, _ = initial_estimates(self._params.model, self._params.settings.arc, y0)
        return np.array([*th, 0.0])

    def step(self, t, y, c, w, P: ArcParams):
        P = self.measured_supply(P, y)
        M, g = P.model, P.settings.arc
        k = arc_period(y, w, [c[i] for i in range(6)], P)
        m, s1 = k.m, k.s1
        load = chamber_load(m.P1, m.P2, k.V1, k.V2, M)
        d_acc, xi_next = _missed_acceleration(k, c[6], P)
        s2 = step2(s1, k.grad, replace(m, qdd_dist=d_acc), k.d, load, k.th, M, g)
        th_next = adapt_estimates(k, adaptation_function(s1, s2, g), P.dt, P)
        s2 = with_theta_rate(s2, *estimate_rate(k, th_next, P), ops.fmax(k.th[3], k.lo[3]))
        cmd = conventional_command(s2.N, load.terms.c1, load.terms.c2, m.P1, m.P2, M, P.ls)
        ie = ops.if_else
        q = m.q
        mode = ie(cmd.extend, T1 + 0.0 * q, ie(s1.P_Lda > 0, T4 + 0.0 * q, T5 + 0.0 * q))
        log = {**k.log(), "z3": s2.z3, "mode": mode, "Q1M": cmd.Q1, "Q2M": cmd.Q2,
               "Q_off": cmd.Q2, "thp1": M.fluid.beta + 0.0 * q, "thp2": 0.0 * q,
               "clip": cmd.clip, "e_off": 0.0 * q, "PLd_dot": s2.PLd_dot, "boost": 0.0 * q}
        pump = four_way_pump_command(k.d, k.th, k.s1, P)
        log.update(F_ahead=pump.F, P_need=pump.P_need)
        return [cmd.u, pump.P_cmd], [*th_next, xi_next], log

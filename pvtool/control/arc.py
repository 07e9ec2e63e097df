"""Adaptive robust (ARC) motion controller, Steps 1 and 2 (DESIGN.md §3, Eqs. (14)-(25)).

Parameters ``theta = [th1..th6] = [Jc/M, Df/M, Tn/M, beta, beta Q~1n, beta Q~2n]``.

Step 1 (virtual load force): ``z1 = q - q_d``, ``z2 = qd - qd_r``, ``qd_r = qd_d - k1 z1``,

    P_Lda = (1/x') [Gc + Jc/th1 (-th1 g lg/le^2 + th2 qd - th3 + g lg/le^2 + qdd_r)]
    P_Ld  = P_Lda - (Jc/th1_min)(1/x') k2 z2                                  Eq. (16)
    phi2  = [(x' P_Lda - Gc)/Jc + g lg/le^2, -qd, 1, 0, 0, 0]                 Eq. (18)

Step 2 (flow): with ``z3 = PL - P_Ld`` and
``PL' = th4 (-a x' qd + c1 Q1M + c2 Q2M) + th5 c1 + th6 c2`` (Eq. (19)), where
``c1 = A1/V1``, ``c2 = A2/V2``, ``a = A1^2/V1 + A2^2/V2``, the controller asks for the
*net flow demand* ``N = c1 Q1M + c2 Q2M``:

    N_a = [-w2 (th1/Jc) x' z2 + th4 a x' qd - th5 c1 - th6 c2 + dP_Ld/dt_c] / th4
    N_s = -k3 z3 / th4_min

Working side P1 solves N for Q1M with Q2M from the off-side regulator,
``Q1M = (N - c2 Q2M) / c1`` -- this is Eq. (22) -- and working side P2 solves it for Q2M,
``Q2M = (N - c1 Q1M) / c2``. The computable part of dP_Ld/dt (Eq. (20)) is

    dP_Ld/dt_c = dP_Ld/dq qd + dP_Ld/dqd qdd_hat + dP_Ld/dq_d qd_d + dP_Ld/dqd_d qdd_d
                 + dP_Ld/dqdd_d qddd_d

with the partial derivatives from CasADi's automatic differentiation and ``qdd_hat`` the
calculable acceleration (Eq. (21)). Adaptation ``theta' = Proj(G (w2 phi2 z2 + phi3 z3))``
(Eqs. (24) and (25)), discretised per control period (:mod:`pvtool.control.projection`).

The ``constp0`` variant (the authors' earlier design) takes the off-side pressure as the
constant P0: PL is built with P0, and the off-side chamber's terms drop out of Eq. (19):
``a = A1^2/V1, c2 = 0`` for working side P1 and ``a = A2^2/V2, c1 = 0`` for working side
P2 (:func:`pressure_terms`; which of the two a controller does is its
:class:`pvtool.control.variants.OffsidePolicy`).

The coupling term ``-w3 (th1/Jc) x' z2`` cancels the cross term ``w2 z2 (th1 x'/Jc) z3``
of the Lyapunov function ``w2 z2^2/2 + z3^2/2`` when ``w3 = w2``; the paper writes Eq. (22)
with ``w3 = 1`` and keeps ``w2`` in the adaptation function only, which is the default
here (both weights are gains).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from pvtool.control.modes import ModeThresholds
from pvtool.model import ops
from pvtool.model.arm import boom_gravity_torque, load_force, payload_lever
from pvtool.model.kinematics import lever_arm
from pvtool.model.params import Rig


@dataclass(frozen=True)
class ArcGains:
    """Gains, adaptation rates and bounds of the ARC controller and regulators (SI).

    The paper's values are kept: k1 = k2 = k3 = 35 1/s, kp = 35 1/s, P0 = 200 kPa,
    G = diag(1e-11, 1e-10, 2e-8, 8e4, 1e-4, 1e-4), Gp = diag(2e4, 1e-6). They work in SI
    units, but in SI most of those rates are slow: th3 (Tn/M) and th4 (beta) move at
    useful rates, th1, th2, th5, th6 and the regulators' thQ hardly move within a run (a
    25 kg payload changes th1 from 1 to 0.44; with G1 = 1e-11 it moves ~1e-3 per run).
    Raising G3 100-fold (alone or with G1, G2) destabilised the loop (the off-side
    pressure fell below -1 bar at the end of the raise, fast and slow-25 kg moves), and
    Gp[1] = 1e-4 cut the RMS off-side error under a 15 % flow-map error from 76 to
    11 kPa (slow) and 565 to 230 kPa (fast) but doubled the peak off-side error on the
    nominal fast move (0.31 to 0.61 MPa), so the paper's rates stay. What the paper does
    not give, or what had to be added:

    * ``w2 = w3 = 1`` (not given in the paper).
    * ``load_init``: th1 starts from the payload that the chamber pressures hold at rest
      at the start of the run (:func:`holding_payload`). Without it (th1 = 1, the paper's
      adaptation alone) the fast move with an unknown 25 kg payload has max |z1| =
      14.7 mrad (paper: < 10 mrad) and the slow one 6.9 mrad; with it 1.7 and 0.12 mrad.
      The payload stays unknown a priori; it is measured, as an operator's controller
      would, from the holding pressures.
    * bounds: th1 in [0.4, 1.1] (up to 30 kg), beta in [0.65, 1.5] x the model's beta
      (covers the +-30 % of the robustness study; the robust terms use the lower bound,
      so the effective pressure-loop gain is k3 beta / beta_min = 54 1/s at nominal
      beta), |Q~n| <= 5e-5 m^3/s.
    * ``makeup`` and ``v_ready``: valve-level additions against cavitation of the
      off-side chamber and against the dead time of a valve crossing its 2 V deadband
      (a small request took ~13 ms to pass any flow, which made limit cycles and, with a
      +30 % beta / +15 % flow-gain plant, P2 < -1 bar at the start of the slow lowering);
      see :func:`pvtool.control.inverse_map.programmable_commands`.

    Parameters
    ----------
    k1, k2, k3 : float
        Position, velocity and load-force feedback gains, 1/s.
    w2 : float
        Weight of ``phi2 z2`` in the adaptation function (Eq. (24)).
    w3 : float
        Weight of the z2 coupling term in Step 2 (Eq. (22): 1).
    G : tuple of 6 floats
        Diagonal adaptation rates of th1..th6.
    kp : float
        Off-side pressure regulator gain, 1/s.
    Gp : tuple of 2 floats
        Adaptation rates of the regulator's [beta, beta Q~].
    P0 : float
        Off-side set pressure, Pa.
    th1_bounds : (lo, hi)
        Bounds of th1 = Jc/M (-); lo = Jc/(Jc + mL_max le^2), 0.4 allows up to 30 kg.
    th2_bounds : (lo, hi)
        Bounds of th2 = Df/M, 1/s.
    th3_bounds : (lo, hi)
        Bounds of th3 = Tn/M, rad/s^2.
    beta_bounds : (lo, hi)
        Bounds of beta (th4 and the regulators' thb) relative to the model's beta.
    Qn_max : float
        Bound of the nominal flow-map error |Q~n| (m^3/s); th5, th6 and the regulators'
        thQ are bounded by beta_max Qn_max.
    th1_init, th3_init : float
        Initial th1 (no payload: 1) and th3 (rad/s^2); th2, th4 start at the model's
        Df/Jc and beta, th5 = th6 = 0 and the regulators at [beta, 0].
    load_init : bool
        Start th1 from the payload held at rest (see above) instead of ``th1_init``.
    makeup : (P_full, P_none)
        Off-side pressures (Pa) below which an off-side inflow request is served in full
        by the cavitation make-up and above which it is not served.
    v_ready : float
        Valves of the active configuration without a request are held this far (V)
        below their deadband instead of at 0 V (0 disables).
    """

    k1: float = 35.0
    k2: float = 35.0
    k3: float = 35.0
    w2: float = 1.0
    w3: float = 1.0
    G: tuple[float, ...] = (1e-11, 1e-10, 2e-8, 8e4, 1e-4, 1e-4)
    kp: float = 35.0
    Gp: tuple[float, ...] = (2e4, 1e-6)
    P0: float = 2.0e5
    th1_bounds: tuple[float, float] = (0.4, 1.1)
    th2_bounds: tuple[float, float] = (0.0, 3.0)
    th3_bounds: tuple[float, float] = (-10.0, 10.0)
    beta_bounds: tuple[float, float] = (0.65, 1.5)
    Qn_max: float = 5.0e-5
    th1_init: float = 1.0
    th3_init: float = 0.0
    load_init: bool = True
    makeup: tuple[float, float] = (5.0e4, 1.5e5)
    v_ready: float = 0.1


@dataclass(frozen=True)
class ArcParams:
    """Everything numeric the ARC controllers use: the controller's own model of the rig
    (may differ from the simulated plant), the gains, the mode thresholds and the control
    period ``dt`` (s). All numbers: changing them does not recompile the engine."""

    model: Rig
    gains: ArcGains
    thresholds: ModeThresholds
    dt: float = 1.0e-3


def estimate_bounds(model: Rig, gains: ArcGains) -> tuple[list[Any], list[Any],
                                                          list[Any], list[Any]]:
    """Bounds ``(lo, hi)`` of th1..th6 and ``(lo, hi)`` of the regulators' [thb, thQ]."""
    beta = model.fluid.beta
    b_lo, b_hi = gains.beta_bounds[0] * beta, gains.beta_bounds[1] * beta
    q_hi = b_hi * gains.Qn_max
    lo = [gains.th1_bounds[0], gains.th2_bounds[0], gains.th3_bounds[0], b_lo, -q_hi, -q_hi]
    hi = [gains.th1_bounds[1], gains.th2_bounds[1], gains.th3_bounds[1], b_hi, q_hi, q_hi]
    return lo, hi, [b_lo, -q_hi], [b_hi, q_hi]


def holding_payload(y0: Any, model: Rig) -> float:
    """Payload (kg) that the measured pressures hold at rest, from Eq. (2) with qd = 0:
    mL g lg(q) = x'(q) (P1 A1 - P2 A2) - Gc(q); ``y0 = [q, qd, P1, P2]``."""
    q, P1, P2 = float(y0[0]), float(y0[2]), float(y0[3])
    xp, Gc, glg = _gravity_terms(q, model)
    PL = load_force(P1, P2, model.cylinder.A1, model.cylinder.A2)
    return float((xp * PL - Gc) / (glg * model.arm.le**2))


def initial_estimates(model: Rig, gains: ArcGains, y0: Any = None) -> tuple[list[float],
                                                                            list[float]]:
    """Initial th1..th6 and regulator [thb, thQ] (floats), clipped into their bounds.

    With ``gains.load_init`` and the first measurement ``y0`` (boom at rest), th1 starts
    at Jc / (Jc + mL le^2) for the payload :func:`holding_payload` (clipped to
    [0, Jc (1/th1_lo - 1) / le^2]); otherwise at ``gains.th1_init``.
    """
    lo, hi, plo, phi_ = estimate_bounds(model, gains)
    Jc, le = model.arm.Jc, model.arm.le
    th1 = gains.th1_init
    if gains.load_init and y0 is not None:
        mL_max = Jc * (1.0 / gains.th1_bounds[0] - 1.0) / le**2
        mL = min(max(holding_payload(y0, model), 0.0), mL_max)
        th1 = Jc / (Jc + mL * le**2)
    th = [th1, model.arm.Df / Jc, gains.th3_init, model.fluid.beta, 0.0, 0.0]
    thp = [model.fluid.beta, 0.0]
    th = [min(max(float(v), float(a)), float(b)) for v, a, b in zip(th, lo, hi, strict=True)]
    thp = [min(max(float(v), float(a)), float(b)) for v, a, b in zip(thp, plo, phi_,
                                                                    strict=True)]
    return th, thp


# ------------------------------------------------------------------ period inputs


@dataclass(frozen=True)
class Measured:
    """Measurements of one control period (floats or SX): angle ``q`` (rad), velocity
    ``qd`` (rad/s) and chamber pressures ``P1``, ``P2`` (Pa)."""

    q: Any
    qd: Any
    P1: Any
    P2: Any

    @classmethod
    def from_vector(cls, y: Any) -> Measured:
        """From the engine's measurement vector ``y = [q, qd, P1, P2]``."""
        return cls(y[0], y[1], y[2], y[3])


@dataclass(frozen=True)
class Desired:
    """Desired motion of one control period (floats or SX): angle ``q_d`` (rad) and its
    derivatives ``qd_d`` (rad/s), ``qdd_d`` (rad/s^2), ``qddd_d`` (rad/s^3)."""

    q_d: Any
    qd_d: Any
    qdd_d: Any
    qddd_d: Any

    @classmethod
    def from_vector(cls, w: Any) -> Desired:
        """From the exogenous inputs ``w = [q_d, qd_d, qdd_d, qddd_d]`` of a period."""
        return cls(w[0], w[1], w[2], w[3])


# ------------------------------------------------------------------------------ Step 1


@dataclass(frozen=True)
class Step1:
    """Step-1 quantities: errors z1 (rad), z2 (rad/s), qdd_r (rad/s^2), P_Lda, P_Ld (N),
    phi2 (regressor of th1..th6)."""

    z1: Any
    z2: Any
    qdd_r: Any
    P_Lda: Any
    P_Ld: Any
    phi2: tuple[Any, ...]


def _gravity_terms(q: Any, model: Rig) -> tuple[Any, Any, Any]:
    """x' (m/rad), Gc (N m) and g lg / le^2 (rad/s^2) at angle q."""
    arm = model.arm
    xp = lever_arm(q, model.geometry)
    Gc = boom_gravity_torque(q, arm)
    glg = arm.g * payload_lever(q, arm) / arm.le**2
    return xp, Gc, glg


def step1(m: Measured, d: Desired, th: Any, model: Rig, gains: ArcGains) -> Step1:
    """Step 1: desired load force P_Ld (N), Eqs. (14)-(18).

    Parameters
    ----------
    m : measurements (only the angle q, rad, and the velocity qd, rad/s, are used)
    d : desired motion (q_d in rad, qd_d in rad/s, qdd_d in rad/s^2 are used)
    th : estimates th1..th6
    model, gains : the controller's rig and gains

    Returns
    -------
    Step1
        z1, z2, qdd_r, P_Lda, P_Ld and the regressor phi2.
    """
    q, qd, q_d, qd_d, qdd_d = m.q, m.qd, d.q_d, d.qd_d, d.qdd_d
    Jc = model.arm.Jc
    xp, Gc, glg = _gravity_terms(q, model)
    z1 = q - q_d
    qd_r = qd_d - gains.k1 * z1
    z2 = qd - qd_r
    qdd_r = qdd_d - gains.k1 * (qd - qd_d)
    th1 = ops.fmax(th[0], gains.th1_bounds[0])
    P_Lda = (Gc + Jc / th1 * (-th1 * glg + th[1] * qd - th[2] + glg + qdd_r)) / xp
    P_Lds1 = -(Jc / gains.th1_bounds[0]) / xp * gains.k2 * z2
    phi2 = ((xp * P_Lda - Gc) / Jc + glg, -qd, 1.0 + 0.0 * qd, 0.0, 0.0, 0.0)
    return Step1(z1, z2, qdd_r, P_Lda, P_Lda + P_Lds1, phi2)


def desired_load_force_gradient(m: Measured, d: Desired, th: Any, model: Rig,
                                gains: ArcGains) -> list[Any]:
    """Partial derivatives of P_Ld (Step 1) by (q, qd, q_d, qd_d, qdd_d), by CasADi AD.

    P_Ld is built on fresh SX symbols, differentiated with ``ca.gradient`` and the
    arguments substituted back, so any inputs (floats or SX) work.

    Returns
    -------
    list of 5 SX
        dP_Ld/dq (N/rad), dP_Ld/dqd (N s/rad), dP_Ld/dq_d (N/rad), dP_Ld/dqd_d
        (N s/rad), dP_Ld/dqdd_d (N s^2/rad).
    """
    s = ca.SX.sym("pld_args", 5)
    pld = step1(Measured(s[0], s[1], m.P1, m.P2), Desired(s[2], s[3], s[4], d.qddd_d), th,
                model, gains).P_Ld
    grad = ca.gradient(pld, s)
    vals = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v
                        for v in (m.q, m.qd, d.q_d, d.qd_d, d.qdd_d)])
    grad = ca.substitute(grad, s, vals)
    return [grad[i] for i in range(5)]


def calculable_acceleration(q: Any, qd: Any, PL: Any, th: Any, model: Rig,
                            gains: ArcGains) -> Any:
    """qdd_hat (rad/s^2), Eq. (21): the model acceleration with the estimates."""
    Jc = model.arm.Jc
    xp, Gc, glg = _gravity_terms(q, model)
    return th[0] / Jc * (xp * PL - Gc) + th[0] * glg - th[1] * qd + th[2] - glg


# ------------------------------------------------------------------------------ Step 2


@dataclass(frozen=True)
class PressureTerms:
    """Coefficients of Eq. (19): PL' = th4 (-a x' qd + c1 Q1M + c2 Q2M) + th5 c1 + th6 c2,
    with a in m^4/m^3 = m, c1, c2 in 1/m."""

    a: Any
    c1: Any
    c2: Any


def pressure_terms(V1: Any, V2: Any, model: Rig, head: bool = True,
                   rod: bool = True) -> PressureTerms:
    """Terms of Eq. (19) with the head and/or rod chamber dynamics included.

    Both for the ``offside`` design; ``constp0`` drops the off-side chamber
    (``rod=False`` for working side P1, ``head=False`` for working side P2).
    """
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    a = 0.0 * V1
    c1 = 0.0 * V1
    c2 = 0.0 * V2
    if head:
        a = a + A1**2 / V1
        c1 = c1 + A1 / V1
    if rod:
        a = a + A2**2 / V2
        c2 = c2 + A2 / V2
    return PressureTerms(a, c1, c2)


@dataclass(frozen=True)
class LoadModel:
    """What the motion controller takes for the chambers in Step 2: the load force
    ``PL`` (N; measured, or built with P0 by ``constp0``) and the coefficients ``terms``
    of Eq. (19) (:func:`pressure_terms`)."""

    PL: Any
    terms: PressureTerms


@dataclass(frozen=True)
class Step2:
    """Step-2 quantities: z3 (N), the net flow demand N = c1 Q1M + c2 Q2M = N_a + N_s
    (m^2/s) with its adaptive and robust parts, dP_Ld/dt_c (N/s), qdd_hat (rad/s^2) and
    phi3 (regressor of th1..th6)."""

    z3: Any
    N: Any
    N_a: Any
    N_s: Any
    PLd_dot: Any
    qdd_hat: Any
    phi3: tuple[Any, ...]


def step2(s1: Step1, grad: list[Any], m: Measured, d: Desired, load: LoadModel, th: Any,
          model: Rig, gains: ArcGains) -> Step2:
    """Step 2: net flow demand N = c1 Q1M + c2 Q2M, Eqs. (19)-(25).

    Parameters
    ----------
    s1 : Step 1 result; grad : :func:`desired_load_force_gradient`
    m : measurements (q in rad and qd in rad/s are used; the pressures enter via
        ``load``)
    d : desired motion (qd_d, qdd_d, qddd_d are used)
    load : load force and Eq. (19) coefficients the controller uses (:class:`LoadModel`)
    th : estimates th1..th6
    model, gains : the controller's rig and gains

    Returns
    -------
    Step2
        z3, N and its parts, dP_Ld/dt_c, qdd_hat and the regressor phi3.
    """
    q, qd, qd_d, qdd_d, qddd_d = m.q, m.qd, d.qd_d, d.qdd_d, d.qddd_d
    PL = load.PL
    Jc = model.arm.Jc
    xp, Gc, glg = _gravity_terms(q, model)
    qdd_hat = calculable_acceleration(q, qd, PL, th, model, gains)
    dq, dqd, dqd_, dqdd_, dqddd_ = grad
    PLd_dot = dq * qd + dqd * qdd_hat + dqd_ * qd_d + dqdd_ * qdd_d + dqddd_ * qddd_d
    z3 = PL - s1.P_Ld
    th4_min = gains.beta_bounds[0] * model.fluid.beta
    th4 = ops.fmax(th[3], th4_min)
    a, c1, c2 = load.terms.a, load.terms.c1, load.terms.c2
    N_a = (-gains.w3 * th[0] / Jc * xp * s1.z2 + th4 * a * xp * qd - th[4] * c1
           - th[5] * c2 + PLd_dot) / th4
    N_s = -gains.k3 * z3 / th4_min
    phi3 = (
        gains.w3 * xp * s1.z2 / Jc - dqd * ((xp * PL - Gc) / Jc + glg),
        dqd * qd,
        -dqd,
        -a * xp * qd + N_a,
        c1,
        c2,
    )
    return Step2(z3, N_a + N_s, N_a, N_s, PLd_dot, qdd_hat, phi3)


def adaptation_function(s1: Step1, s2: Step2, gains: ArcGains) -> list[Any]:
    """tau = w2 phi2 z2 + phi3 z3, Eq. (24)."""
    return [gains.w2 * p2 * s1.z2 + p3 * s2.z3
            for p2, p3 in zip(s1.phi2, s2.phi3, strict=True)]

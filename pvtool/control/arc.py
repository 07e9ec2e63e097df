"""Adaptive robust (ARC) motion controller, Steps 1 and 2, Eqs. (14)-(25)
(docs/control.md, "ARC motion controller").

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

from dataclasses import dataclass, replace
from typing import Any

import casadi as ca

from pvtool.control.settings import ArcGains
from pvtool.model import ops
from pvtool.model.arm import boom_gravity_torque, payload_lever
from pvtool.model.kinematics import lever_arm
from pvtool.model.params import Rig

# ------------------------------------------------------------------ period inputs


@dataclass(frozen=True)
class Measured:
    """Measurements of one control period (floats or SX): angle ``q`` (rad), velocity
    ``qd`` (rad/s) and chamber pressures ``P1``, ``P2`` (Pa); ``qdd_dist`` (rad/s^2), the
    acceleration the model misses as the observer estimates it from the measured
    velocity (:func:`acceleration_observer`; 0: none), which Step 2 adds to qdd_hat."""

    q: Any
    qd: Any
    P1: Any
    P2: Any
    qdd_dist: Any = 0.0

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


def gravity_terms(q: Any, model: Rig) -> tuple[Any, Any, Any]:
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
    xp, Gc, glg = gravity_terms(q, model)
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


def desired_load_force_theta_gradient(m: Measured, d: Desired, th: Any, model: Rig,
                                      gains: ArcGains) -> list[Any]:
    """Partial derivatives of P_Ld (Step 1) by the estimates th1, th2, th3 (N, N s, N s^2),
    by CasADi AD: with the adaptation's th_hat' they give the part
    dP_Ld/dth_hat th_hat' of dP_Ld/dt that the controller knows (Eq. (20))."""
    s = ca.SX.sym("pld_th", 3)
    pld = step1(m, d, [s[0], s[1], s[2], *th[3:]], model, gains).P_Ld
    grad = ca.gradient(pld, s)
    vals = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in th[:3]])
    grad = ca.substitute(grad, s, vals)
    return [grad[i] for i in range(3)]


def calculable_acceleration(q: Any, qd: Any, PL: Any, th: Any, model: Rig,
                            gains: ArcGains) -> Any:
    """qdd_hat (rad/s^2), Eq. (21): the model acceleration with the estimates."""
    Jc = model.arm.Jc
    xp, Gc, glg = gravity_terms(q, model)
    return th[0] / Jc * (xp * PL - Gc) + th[0] * glg - th[1] * qd + th[2] - glg


def acceleration_observer(xi: Any, qd: Any, qdd_hat: Any, tau: Any, dt: Any
                          ) -> tuple[Any, Any]:
    """The acceleration (rad/s^2) the model's qdd_hat (Eq. (21)) misses, a first-order
    filter of qdd - qdd_hat built from the measured velocity alone, and the observer's
    next state.

    With L = 1/tau: ``d = xi + L qd``, ``xi' = -L xi - L (L qd + qdd_hat)``, so that
    ``d' = L (qdd - qdd_hat - d)``. An external torque the estimates do not hold (th3 is
    held: it is collinear with the payload's gravity on the paper's moves) makes qdd_hat
    predict an acceleration the boom does not have; in dP_Ld/dt (Eq. (20)) that false
    rate cancelled the robust feedback on z3 and left a steady 9 kN force error with an
    overrunning load. ``tau`` (s) <= 0 switches it off (d = 0).

    Parameters
    ----------
    xi : observer state (rad/s^2); qd : measured velocity (rad/s)
    qdd_hat : the model's acceleration (rad/s^2) with the measured load force
    tau : time constant (s); dt : control period (s)

    Returns
    -------
    tuple
        The missed acceleration d (rad/s^2) and the next state xi.
    """
    on = ops.if_else(tau > 0.0, 1.0, 0.0)
    L = on / ops.fmax(tau, 1.0e-9)
    d = on * (xi + L * qd)
    return d, on * (xi + dt * (-L * xi - L * (L * qd + qdd_hat)))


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
    m : measurements (q in rad, qd in rad/s and the observer's qdd_dist in rad/s^2 are
        used; the pressures enter via ``load``)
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
    xp, Gc, glg = gravity_terms(q, model)
    qdd_hat = calculable_acceleration(q, qd, PL, th, model, gains) + m.qdd_dist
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


def with_theta_rate(s2: Step2, dPLd_dth: list[Any], th_rate: list[Any], th4: Any) -> Step2:
    """Step 2 with the estimates' rate in the compensated part: dP_Ld/dt_c gains
    ``sum_i dP_Ld/dth_i th_i'`` (N/s, :func:`desired_load_force_theta_gradient`) and the
    net flow demand its share ``/ th4`` (m^2/s); ``th4`` as used in :func:`step2`."""
    extra = 0.0
    for g, r in zip(dPLd_dth, th_rate, strict=True):
        extra = extra + g * r
    N_a = s2.N_a + extra / th4
    return replace(s2, N=N_a + s2.N_s, N_a=N_a, PLd_dot=s2.PLd_dot + extra)


def adaptation_function(s1: Step1, s2: Step2, gains: ArcGains) -> list[Any]:
    """tau = w2 phi2 z2 + phi3 z3, Eq. (24)."""
    return [gains.w2 * p2 * s1.z2 + p3 * s2.z3
            for p2, p3 in zip(s1.phi2, s2.phi3, strict=True)]

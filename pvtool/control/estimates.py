"""Estimates of the ARC controllers: projection bounds, adaptation rates, initial values.

The motion controller estimates ``theta = [th1..th6] = [Jc/M, Df/M, Tn/M, beta,
beta Q~1n, beta Q~2n]`` (Eq. (13)), the off-side regulators ``[thb, thQ] = [beta,
beta Q~n]`` (Eq. (8)). Each estimate lives in a projection box; the adaptation rates
are normalised to the box (:func:`adaptation_rates`), so one set of rates works for
quantities as different as a payload ratio and a bulk modulus in Pa.
"""

from __future__ import annotations

from typing import Any

from pvtool.control.arc import gravity_terms
from pvtool.control.settings import ArcGains
from pvtool.model.arm import load_force
from pvtool.model.params import Rig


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
    xp, Gc, glg = gravity_terms(q, model)
    PL = load_force(P1, P2, model.cylinder.A1, model.cylinder.A2)
    return float((xp * PL - Gc) / (glg * model.arm.le**2))


def initial_estimates(model: Rig, gains: ArcGains, y0: Any = None) -> tuple[list[float],
                                                                            list[float]]:
    """Initial th1..th6 and regulator [thb, thQ] (floats), clipped into their bounds.

    With ``gains.load_init`` and the first measurement ``y0`` (boom at rest), th1 starts
    at Jc / (Jc + mL le^2) for the payload :func:`holding_payload` (clipped to
    [0, Jc (1/th1_lo - 1) / le^2]); otherwise at ``gains.th1_init``. th2 = Df/M starts
    at th1 Df/Jc, the damping of the same payload.
    """
    lo, hi, plo, phi_ = estimate_bounds(model, gains)
    Jc, le = model.arm.Jc, model.arm.le
    th1 = gains.th1_init
    if gains.load_init and y0 is not None:
        mL_max = Jc * (1.0 / gains.th1_bounds[0] - 1.0) / le**2
        mL = min(max(holding_payload(y0, model), 0.0), mL_max)
        th1 = Jc / (Jc + mL * le**2)
    # th2 = Df/M = th1 Df/Jc: consistent with the payload th1 stands for
    th = [th1, th1 * model.arm.Df / Jc, gains.th3_init, model.fluid.beta, 0.0, 0.0]
    thp = [model.fluid.beta, 0.0]
    th = [min(max(float(v), float(a)), float(b)) for v, a, b in zip(th, lo, hi, strict=True)]
    thp = [min(max(float(v), float(a)), float(b)) for v, a, b in zip(thp, plo, phi_,
                                                                    strict=True)]
    return th, thp




def adaptation_rates(gamma: Any, lo: Any, hi: Any) -> list[Any]:
    """Physical adaptation rates ``Gamma_i = gamma_i s_i^2`` of estimates adapted in
    normalised form ``d_i = (theta_i - c_i) / s_i``, with ``c_i``, ``s_i`` the centre and
    half-width of the projection box ``[lo_i, hi_i]``.

    With ``d_i' = gamma_i s_i tau_i`` (the normalised adaptation function
    ``s_i tau_i``), ``theta_i' = s_i d_i' = gamma_i s_i^2 tau_i``: ``gamma`` is in 1/s
    per unit of the normalised adaptation function, the same for every parameter kind.
    """
    return [g * (0.5 * (b - a)) ** 2 for g, a, b in zip(gamma, lo, hi, strict=True)]

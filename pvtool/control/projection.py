"""Discontinuous projection of adaptive estimates onto known bounds (ARC, Yao 1997).

Continuous time, for a box ``[lo, hi]`` and a diagonal adaptation rate:

    Proj(theta, r)_i = 0     if theta_i >= hi_i and r_i > 0, or theta_i <= lo_i and r_i < 0
                     = r_i   otherwise

so the estimate never leaves the box. The controller updates its estimates once per
control period ``dt``; the discrete counterpart used there is

    theta_next = clip(theta + dt * Gamma * tau, lo, hi),

which equals an Euler step of the projected law whenever the step does not cross a bound
and stops exactly at the bound when it would. Both work on floats, numpy arrays and
CasADi SX (element-wise over sequences).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pvtool.model import ops


def proj_rate(theta: Any, rate: Any, lo: Any, hi: Any) -> Any:
    """Projected rate of one estimate: 0 where ``rate`` would push it out of [lo, hi]."""
    out_hi = ops.if_else(theta >= hi, ops.fmax(rate, 0.0), 0.0 * rate)
    out_lo = ops.if_else(theta <= lo, ops.fmin(rate, 0.0), 0.0 * rate)
    return rate - out_hi - out_lo


def project_step(theta: Sequence[Any], gamma: Sequence[Any], tau: Sequence[Any], dt: Any,
                 lo: Sequence[Any], hi: Sequence[Any]) -> list[Any]:
    """One control period of the projected adaptation law, element-wise.

    Parameters
    ----------
    theta : current estimates
    gamma : diagonal of the adaptation rate matrix
    tau : adaptation function (same units as theta / (gamma * s))
    dt : control period, s
    lo, hi : bounds of each estimate

    Returns
    -------
    list
        ``clip(theta_i + dt gamma_i tau_i, lo_i, hi_i)``.
    """
    return [ops.clip(th + dt * g * r, a, b)
            for th, g, r, a, b in zip(theta, gamma, tau, lo, hi, strict=True)]

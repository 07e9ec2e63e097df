"""Off-side pressure regulators (Eqs. (8)-(12)) and the projection of the estimates."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.control.projection import proj_rate, project_step
from pvtool.control.regulator import (
    RegulatorGains,
    RegulatorInput,
    adapt,
    offside_p1,
    offside_p2,
)

BETA = 7.0e8
BETA_MIN = 0.65 * BETA
KP = 35.0
P0 = 2.0e5
A1, A2 = 2.027e-3, 1.069e-3
V1, V2 = 6.0e-4, 5.0e-4
XP = 0.22  # x' (m/rad)
GAINS = RegulatorGains(KP, BETA_MIN, P0)


def _dP2(P2, Q2, qd, beta=BETA, Qerr=0.0):
    """Rod-side pressure rate of the plant, Eq. (3), with a flow-map error Qerr."""
    return beta / V2 * (A2 * XP * qd - (Q2 + Qerr))


def _dP1(P1, Q1, qd, beta=BETA, Qerr=0.0):
    return beta / V1 * (-A1 * XP * qd + Q1 + Qerr)


@pytest.mark.parametrize("qd", [-1.0, 0.0, 0.3])
@pytest.mark.parametrize("P2", [5.0e4, 2.0e5, 6.0e5])
def test_p2_regulator_error_dynamics(P2, qd):
    """Exact estimates: e' = -kp beta/beta_min e, whatever the motion."""
    out = offside_p2(RegulatorInput(P2, V2, A2, qd, XP, [BETA, 0.0]), GAINS)
    assert out.e == pytest.approx(P2 - P0)
    de = _dP2(P2, out.Q, qd)
    assert de == pytest.approx(-KP * BETA / BETA_MIN * (P2 - P0), rel=1e-9, abs=1e-3)


@pytest.mark.parametrize("qd", [-1.0, 0.0, 0.3])
@pytest.mark.parametrize("P1", [5.0e4, 2.0e5, 6.0e5])
def test_p1_regulator_error_dynamics_has_its_own_signs(P1, qd):
    out = offside_p1(RegulatorInput(P1, V1, A1, qd, XP, [BETA, 0.0]), GAINS)
    de = _dP1(P1, out.Q, qd)
    assert de == pytest.approx(-KP * BETA / BETA_MIN * (P1 - P0), rel=1e-9, abs=1e-3)
    # more head inflow is needed when P1 is below P0
    low = offside_p1(RegulatorInput(P0 - 1e5, V1, A1, qd, XP, [BETA, 0.0]), GAINS)
    high = offside_p1(RegulatorInput(P0 + 1e5, V1, A1, qd, XP, [BETA, 0.0]), GAINS)
    assert low.Q > high.Q


def test_p2_model_compensation_uses_flow_error_estimate():
    """With thQ = beta Q~ the regulator cancels a constant flow-map error Q~."""
    Qerr = 2.0e-6
    out = offside_p2(RegulatorInput(P0, V2, A2, 0.1, XP, [BETA, BETA * Qerr]), GAINS)
    assert _dP2(P0, out.Q, 0.1, Qerr=Qerr) == pytest.approx(0.0, abs=1e-3)


def test_p2_adaptation_learns_a_flow_error_and_holds_P0():
    """Closed loop with a constant flow-map error: the estimate converges towards
    beta Q~ and the pressure error shrinks below the proportional-only error."""
    Qerr, dt = 3.0e-6, 1.0e-4
    Gp = (2.0e4, 1.0e-4)
    lo, hi = [BETA_MIN, -1e5], [1.5 * BETA, 1e5]
    P2, thp = P0, [BETA, 0.0]
    for _ in range(int(3.0 / dt)):
        out = offside_p2(RegulatorInput(P2, V2, A2, 0.05, XP, thp), GAINS)
        P2 += dt * _dP2(P2, out.Q, 0.05, Qerr=Qerr)
        thp = adapt(thp, out, Gp, dt, lo, hi)
    e_prop = Qerr * BETA_MIN / (KP * V2)  # steady error without adaptation
    assert abs(P2 - P0) < 0.2 * e_prop
    assert thp[1] == pytest.approx(BETA * Qerr, rel=0.2)


def test_adaptation_direction():
    """tau = phi e: a pressure above P0 with phi_Q = -1/V2 lowers thQ."""
    out = offside_p2(RegulatorInput(P0 + 1e5, V2, A2, 0.0, XP, [BETA, 0.0]), GAINS)
    nxt = adapt([BETA, 0.0], out, (2e4, 1e-6), 1e-3, [BETA_MIN, -1e5], [2 * BETA, 1e5])
    assert nxt[1] < 0.0
    out1 = offside_p1(RegulatorInput(P0 + 1e5, V1, A1, 0.0, XP, [BETA, 0.0]), GAINS)
    nxt1 = adapt([BETA, 0.0], out1, (2e4, 1e-6), 1e-3, [BETA_MIN, -1e5], [2 * BETA, 1e5])
    assert nxt1[1] > 0.0


def test_projection_keeps_estimates_in_bounds():
    lo, hi = [0.0, -1.0], [1.0, 1.0]
    th = project_step([0.99, -0.5], [1.0, 1.0], [100.0, -100.0], 1.0, lo, hi)
    assert th == [1.0, -1.0]
    th = project_step([0.5, 0.0], [1.0, 2.0], [0.1, 0.1], 1.0, lo, hi)
    assert th == pytest.approx([0.6, 0.2])


def test_continuous_projection_rate():
    assert proj_rate(1.0, 2.0, 0.0, 1.0) == 0.0  # at the upper bound, pushed out
    assert proj_rate(1.0, -2.0, 0.0, 1.0) == -2.0  # pulled back in
    assert proj_rate(0.0, -2.0, 0.0, 1.0) == 0.0
    assert proj_rate(0.5, 3.0, 0.0, 1.0) == 3.0
    r = proj_rate(np.array([0.0, 0.5, 1.0]), np.array([-1.0, -1.0, 1.0]), 0.0, 1.0)
    assert np.allclose(r, [0.0, -1.0, 0.0])


def test_regulator_accepts_sx():
    import casadi as ca

    s = ca.SX.sym("s", 3)
    out = offside_p2(RegulatorInput(s[0], V2, A2, s[1], XP, [s[2], 0.0]), GAINS)
    f = ca.Function("f", [s], [out.Q])
    ref = offside_p2(RegulatorInput(3e5, V2, A2, 0.2, XP, [BETA, 0.0]), GAINS).Q
    assert float(f([3e5, 0.2, BETA])) == pytest.approx(ref)

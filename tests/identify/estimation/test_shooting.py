"""The bounded Gauss-Newton step of stage 2 (pvtool.identify.estimation.shooting.bounded_step),
against scipy's bounded least squares on the same quadratic model and a closed form."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from pvtool.identify.estimation.shooting import bounded_step


def _model(H, g, lam):
    Hl = H + lam * np.diag(np.diag(H))
    return lambda d: 0.5 * d @ Hl @ d + g @ d


def test_unbounded_step_is_the_newton_step():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(20, 4))
    H, g = A.T @ A, rng.normal(size=4)
    d = bounded_step(H, g, 0.0, np.zeros(4), np.full(4, -1e9), np.full(4, 1e9))
    np.testing.assert_allclose(d, -np.linalg.solve(H, g), rtol=1e-9)


def test_bounds_hold_and_the_step_is_the_bounded_minimum():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(30, 5)) * np.array([1e6, 1.0, 1e-3, 10.0, 1.0])
    H, g = A.T @ A, rng.normal(size=5) * np.array([1e6, 1.0, 1e-3, 10.0, 1.0])
    theta, lb, ub = np.zeros(5), np.full(5, -0.1), np.full(5, 0.1)
    d = bounded_step(H, g, 1e-3, theta, lb, ub)
    assert np.all(theta + d >= lb - 1e-12) and np.all(theta + d <= ub + 1e-12)
    f = _model(H, g, 1e-3)
    ref = minimize(f, np.zeros(5), jac=lambda x: (H + 1e-3 * np.diag(np.diag(H))) @ x + g,
                   bounds=list(zip(lb, ub, strict=True)), method="L-BFGS-B",
                   options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000})
    assert f(d) <= ref.fun + 1e-9 * abs(ref.fun)


def test_an_indefinite_matrix_still_gives_a_finite_descent_step():
    # a condensed Gauss-Newton matrix whose Schur complement cancelled to a negative
    # diagonal entry (as on a long log with steps in its signals): no LinAlgError
    H = np.array([[-4.4e12, 1e9], [1e9, 3.2e10]])
    g = np.array([3.1e13, -8.1e7])
    theta, lb, ub = np.array([1.0, 1.0]), np.array([0.5, 0.0]), np.array([2.0, 1000.0])
    d = bounded_step(H, g, 1e-3, theta, lb, ub)
    assert np.all(np.isfinite(d))
    assert np.all(theta + d >= lb - 1e-12) and np.all(theta + d <= ub + 1e-12)
    assert g @ d < 0.0  # downhill for the gradient

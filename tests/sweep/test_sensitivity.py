"""Sobol indices against a closed form: the Ishigami function (Ishigami and Homma 1990;
the test function of scipy's sobol_indices), through the sweep's own design."""

from __future__ import annotations

import math

import numpy as np
from sweepcase import write_spec

from pvtool.sweep.design import make_design
from pvtool.sweep.sensitivity import group_indices
from pvtool.sweep.spec import load_spec

ISHIGAMI_SPEC = """[sweep]
format = 1
design = "sobol"
samples = 1024
seed = 7

[[scenario]]
trajectory = "slow"
controllers = ["offside"]

[parameters]
beta = {uniform = [-3.141592653589793, 3.141592653589793]}
K = {uniform = [-3.141592653589793, 3.141592653589793]}
Df = {uniform = [-3.141592653589793, 3.141592653589793]}
"""


def _closed_form(a: float = 7.0, b: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """First-order and total indices of sin x1 + a sin^2 x2 + b x3^4 sin x1."""
    pi = math.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 / 18 - b**2 * pi**8 / 50
    var = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / var, np.array([v1 + v13, v2, v13]) / var


def test_ishigami_indices_and_intervals(tmp_path):
    spec = load_spec(write_spec(tmp_path, ISHIGAMI_SPEC))
    design = make_design(spec)
    x1, x2, x3 = design.values.T
    f = np.sin(x1) + 7.0 * np.sin(x2) ** 2 + 0.1 * x3**4 * np.sin(x1)
    est, low, high = group_indices(f.reshape(5, 1024), 3, spec.seed, n_resamples=199)
    s1, st = _closed_form()
    np.testing.assert_allclose(est[:3], s1, atol=0.06)
    np.testing.assert_allclose(est[3:], st, atol=0.06)
    assert np.all(low <= est) and np.all(est <= high)
    assert np.all(high - low < 0.3)
    again = group_indices(f.reshape(5, 1024), 3, spec.seed, n_resamples=199)
    np.testing.assert_array_equal(again[1], low)  # the seed fixes the intervals

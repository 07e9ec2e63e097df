"""Tests of pvtool.sim.chain: the unrolled chain of periods equals CasADi's mapaccum."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pvtool.sim.chain import repeat_periods


def _step() -> ca.Function:
    """A toy period with the engine's signature: (xp, xc, w, h, pd, pcd) -> (xp', xc', log)."""
    xp, xc, w, h = ca.MX.sym("xp", 2), ca.MX.sym("xc", 1), ca.MX.sym("w", 1), ca.MX.sym("h")
    pd, pc = ca.MX.sym("pd", 3), ca.MX.sym("pcd", 2)
    xp1 = ca.vertcat(xp[0] + h * xp[1], xp[1] + h * (w - pd[0] * xp[0] - pd[1] * xp[1]))
    xc1 = xc + h * (pc[0] * xp[0] - pc[1] * xc)
    return ca.Function("toy", [xp, xc, w, h, pd, pc],
                       [xp1, xc1, ca.vertcat(xp[0], xc, pd[2] * w)])


@pytest.mark.parametrize("n", [1, 7, 10, 123, 1000])
def test_repeat_periods_equals_mapaccum(n):
    step = _step()
    rng = np.random.default_rng(n)
    W = rng.normal(size=(1, n))
    args = ([0.1, -0.2], [0.3], W, 1e-2, [4.0, 0.5, 2.0], [1.5, 0.7])
    xp_end, xc_end, log = (np.asarray(a) for a in repeat_periods(step, n)(*args))
    ref = step.mapaccum("ref", n, [0, 1], [0, 1])
    xs, cs, lg = (np.asarray(a) for a in ref(*args[:2], W, *(np.tile(np.atleast_2d(
        np.asarray(a, dtype=float)).reshape(-1, 1), (1, n)) for a in args[3:])))
    np.testing.assert_array_equal(log, lg)
    np.testing.assert_array_equal(xp_end.ravel(), xs[:, -1])
    np.testing.assert_array_equal(xc_end.ravel(), cs[:, -1])

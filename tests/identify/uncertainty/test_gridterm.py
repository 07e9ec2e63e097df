"""The flow tables' grid term (pvtool.identify.uncertainty.gridterm): the closed form on a
quadratic, and the claim it makes checked against least-squares fits of piecewise-linear
tables to smooth curves, computed here with numpy alone."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.identify.parameters import (
    AT_BOUND,
    ESTIMATED,
    FROM_STAGE1,
    NOT_DETERMINED,
    ParameterSet,
)
from pvtool.identify.uncertainty.gridterm import grid_error_bound, grid_figures, grid_variance
from pvtool.model.params import Rig

#: The nominal rig's opening grid (data/rig.toml), V.
GRID = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
#: Half-width of the interval +- 1.96 SE when the grid term is the whole SE, in units of b.
HALF_WIDTH = 1.959964 / np.sqrt(3.0)


def test_quadratic_closed_form():
    # K = a s + c s^2: every second divided difference is 2 c, so an interval of width h
    # has the bound h^2 |2 c| / 8 and a knot the larger of its two intervals'.
    a, c = 4.0e-8, -2.5e-9
    K = a * GRID + c * GRID ** 2
    h = np.diff(GRID)
    b_int = h ** 2 * abs(2.0 * c) / 8.0
    expect = np.append(np.maximum(b_int[:-1], b_int[1:]), b_int[-1])
    np.testing.assert_allclose(grid_error_bound(GRID, K), expect, rtol=1e-9)
    # the interpolation error of a quadratic at an interval's middle is exactly that bound
    mid = 0.5 * (GRID[3] + GRID[4])
    err = np.interp(mid, GRID, K) - (a * mid + c * mid ** 2)
    assert abs(err) == pytest.approx(b_int[3], rel=1e-9)


def test_linear_table_has_no_grid_term():
    K = 7.5e-8 * GRID
    assert np.all(np.abs(grid_error_bound(GRID, K)) <= 1e-12 * K.max())


def test_curvature_only_from_informed_knots():
    K = 4.0e-8 * GRID - 2.5e-9 * GRID ** 2
    informed = np.ones(GRID.size - 1, dtype=bool)
    informed[5:] = False  # knots 6..9 (5 V and up) not from the data
    b = grid_error_bound(GRID, K, informed)
    full = grid_error_bound(GRID, K)
    # knots whose intervals' ends have a known curvature keep it ...
    np.testing.assert_allclose(b[:4], full[:4], rtol=1e-12)
    # ... an interval with no informed end has none
    assert np.all(b[6:] == 0.0)


def _basis(s: np.ndarray) -> np.ndarray:
    """Hat functions of the knots 1..n-1 at ``s`` (K[0] = 0), by numpy's interpolation."""
    return np.column_stack([np.interp(s, GRID, np.eye(GRID.size)[j])
                            for j in range(1, GRID.size)])


CURVES = (
    lambda s: s ** 1.3,
    lambda s: np.sqrt(s + 0.3) - np.sqrt(0.3),
    lambda s: 1.0 - np.exp(-s / 3.0),
    lambda s: s + 0.05 * s ** 2,
    lambda s: np.sin(s / 3.0),
    lambda s: s ** 2,
)


def test_least_squares_knots_within_the_interval_the_term_gives():
    # Weighted least-squares fits of the table to smooth monotone curves, with data spread
    # unevenly over the openings (the weighting of a real log): each fitted knot is off
    # the curve, and without noise the interval +- 1.96 SE with SE^2 = b^2 / 3 of the
    # fitted table's own curvature must contain the curve's value.
    rng = np.random.default_rng(12)
    ratios = []
    for trial in range(600):
        f = CURVES[trial % len(CURVES)]
        s = np.concatenate([rng.uniform(0.0, 8.0, 2000),
                            8.0 * rng.beta(rng.uniform(0.3, 3.0), rng.uniform(0.3, 3.0), 2000)])
        w = rng.uniform(0.1, 1.0, s.size) * (
            1.0 + 5.0 * rng.uniform() * np.exp(-(s - rng.uniform(0.0, 8.0)) ** 2))
        sw = np.sqrt(w)
        K, *_ = np.linalg.lstsq(_basis(s) * sw[:, None], f(s) * sw, rcond=None)
        err = np.abs(K - f(GRID[1:]))
        b = grid_error_bound(GRID, np.concatenate([[0.0], K]))
        assert np.all(err <= HALF_WIDTH * b), (trial, err / b)
        ratios.append(err / b)
    r = np.concatenate(ratios)
    # the bound is not vacuous: the errors reach a good part of it
    assert np.median(r) > 0.2 and r.max() > 0.8


def test_grid_variance_only_on_knots_with_a_standard_error(rig: Rig):
    grid = np.asarray(rig.valves[0].opening_grid)
    K = tuple(tuple(4.0e-8 * grid - 2.5e-9 * grid ** 2) for _ in range(5))
    values = ParameterSet(beta=8.3e8, alpha0=0.0, deadbands=(2.0,) * 5, K=K)
    st = [[ESTIMATED] * grid.size for _ in range(5)]
    st[0][1], st[0][2], st[1][3] = FROM_STAGE1, AT_BOUND, NOT_DETERMINED
    status = ParameterSet(beta=ESTIMATED, alpha0=ESTIMATED, deadbands=(ESTIMATED,) * 5,
                          K=tuple(tuple(k) for k in st))
    v = grid_variance(values, status, rig)
    assert v.beta == v.alpha0 == 0.0 and v.deadbands == (0.0,) * 5
    b0 = grid_error_bound(grid, K[0])
    assert v.K[0][0] == 0.0  # K[0] = 0 exact
    assert v.K[0][1] == pytest.approx(b0[0] ** 2 / 3.0, rel=1e-12)
    assert v.K[0][2] == 0.0  # at a bound: no SE, no term (its value still counts)
    np.testing.assert_allclose(v.K[0][3:], b0[2:] ** 2 / 3.0, rtol=1e-12)
    assert v.K[1][3] == 0.0
    n, rel = grid_figures(values, v)
    assert n == sum(x > 0.0 for x in v.entries())
    assert rel == pytest.approx(max(np.sqrt(v.K[i]).max() / max(K[i]) for i in range(5)),
                                rel=1e-12)
    assert grid_figures(values, v.map(lambda _: 0.0)) == (0, 0.0)

"""The flow tables' grid term: the knots' uncertainty from a piecewise-linear table.

The model's flow tables are piecewise linear between the knots of the rig's opening grid
(:func:`~pvtool.model.valves.table_gain`); a real cartridge's curve is smooth. A
least-squares fit of such a table to a curve ``f`` puts each knot off the curve by a
weighted mean of the interpolation error ``I f - f`` over the knot's two intervals, and on
an interval of width ``h`` that error lies between 0 and ``h^2 |f''| / 8`` (the linear
interpolant's error bound; de Boor, *A Practical Guide to Splines*, rev. ed., Springer
2001, ch. III). The standard errors of the fit do not contain that error: it is there
without any noise, and it is a bias of the same sign along a curve of one sign of
curvature.

:func:`grid_error_bound` takes ``f''`` from the fitted table's own second divided
differences, the larger of its two ends for an interval and, for a knot, the larger of
its two intervals' bounds ``b``. :func:`grid_variance` enters each bound as a rectangular
distribution of half-width ``b`` (GUM, JCGM 100:2008, 4.3.7): variance ``b^2 / 3``, added to
the covariance of the knots that carry a standard error, so that the interval
``+- 1.96 SE`` is at least ``+- 1.13 b``. For a linear table the second differences are
noise only and the term is negligible next to the standard error.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pvtool.identify.parameters import AT_BOUND, ESTIMATED, FROM_STAGE1, ParameterSet
from pvtool.model.params import Rig

#: Statuses of the knots whose values come from the data (their curvature is used).
INFORMED = (ESTIMATED, AT_BOUND, FROM_STAGE1)
#: Statuses of the knots that carry a standard error (the term is added to them).
WITH_SE = (ESTIMATED, FROM_STAGE1)


def grid_error_bound(grid: Sequence[float], K: Sequence[float],
                     informed: Sequence[bool] | None = None) -> np.ndarray:
    """Bound of each knot's grid (interpolation) error, ``h^2 |f''| / 8``.

    Parameters
    ----------
    grid : sequence of float
        Opening grid above the deadband, V, from 0.
    K : sequence of float
        The table at the grid, m^3/s/sqrt(Pa), ``K[0] = 0``.
    informed : sequence of bool, optional
        Per knot 1..n-1, whether its value comes from the data; the curvature is taken
        only at knots whose neighbours and themselves are informed (``K[0]`` always is).
        Default: all.

    Returns
    -------
    numpy.ndarray
        Per knot 1..n-1, the bound b in m^3/s/sqrt(Pa) (0 where no curvature is known).
    """
    g = np.asarray(grid, dtype=float)
    k = np.asarray(K, dtype=float)
    n = g.size
    ok = np.ones(n, dtype=bool)
    if informed is not None:
        ok[1:] = np.asarray(informed, dtype=bool)
    h = np.diff(g)
    slope = np.diff(k) / h
    f2 = np.full(n, np.nan)  # second divided differences at the interior knots, 1/V^2
    inner = ok[:-2] & ok[1:-1] & ok[2:]
    f2[1:-1] = np.where(inner, 2.0 * np.diff(slope) / (h[:-1] + h[1:]), np.nan)
    if n > 2:  # the ends take their neighbour's curvature
        f2[0], f2[-1] = f2[1], f2[-2]
    a = np.abs(f2)
    with np.errstate(invalid="ignore"):
        curv = np.fmax(a[:-1], a[1:])
    b_int = np.nan_to_num(h ** 2 * curv / 8.0)  # per interval
    b = np.empty(n - 1)
    b[:-1] = np.maximum(b_int[:-1], b_int[1:])
    b[-1] = b_int[-1]
    return b


def grid_variance(values: ParameterSet[float], status: ParameterSet[str], rig: Rig
                  ) -> ParameterSet[float]:
    """Variance of the grid term per quantity: ``b^2 / 3`` for the knots that carry a
    standard error (status estimated or from stage 1), 0 elsewhere (beta, alpha0, the
    deadbands, knots without a standard error); in (m^3/s/sqrt(Pa))^2. ``values``: the
    tables fitted, ``status``: each knot's status, ``rig``: the opening grids."""
    tables = []
    for v, K, st in zip(rig.valves, values.K, status.K, strict=True):
        knots = np.asarray(st[1:], dtype=object)
        b = grid_error_bound(v.opening_grid, K, np.isin(knots, INFORMED))
        tables.append((0.0, *np.where(np.isin(knots, WITH_SE), b ** 2 / 3.0, 0.0)))
    return ParameterSet(beta=0.0, alpha0=0.0, deadbands=(0.0,) * len(tables),
                        K=tuple(tuple(float(x) for x in t) for t in tables))


def grid_figures(values: ParameterSet[float], grid_var: ParameterSet[float]
                 ) -> tuple[int, float]:
    """The number of knots with a grid term, and its largest standard deviation over the
    valve's largest knot (its full-open gain; -); ``(0, 0.0)`` without one."""
    var = [np.asarray(v[1:], dtype=float) for v in grid_var.K]
    if not any(np.any(v > 0.0) for v in var):
        return 0, 0.0
    rel = [np.sqrt(v).max() / max(float(np.max(np.asarray(K[1:], dtype=float))), 1e-300)
           for v, K in zip(var, values.K, strict=True)]
    return int(sum(np.sum(v > 0.0) for v in var)), float(max(rel))

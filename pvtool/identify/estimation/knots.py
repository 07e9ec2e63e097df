"""Knot bookkeeping of the flow tables, shared by both identification stages.

A valve's table ``K`` over its opening grid (V above the deadband) is estimated at its
*free* knots only (:class:`FreeSet`; ``K[0] = 0`` by definition of the deadband). The
other knots follow them (:func:`knot_map`): between two free knots the linear
interpolation of the two, below the lowest free knot the line from 0 to it, above the
highest one either held flat or left out. The free knots are the cumulative sums of
non-negative increments (:func:`increment_map`), so a monotone non-negative table is a
problem with bounds ``d >= 0``. In the model, the knots above the highest free one keep
their nominal values, raised where needed to stay monotone (:func:`fill_table`), and the
samples where a valve is open beyond its highest free knot are left out of both fits
(:func:`beyond_identified`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.identify.settings import EquationErrorSettings
from pvtool.model.params import Rig, Valve

#: Scale of the knot increments in the solvers, m^3/s/sqrt(Pa).
K_SCALE = 1.0e-7


@dataclass(frozen=True)
class FreeSet:
    """Which valves and knots are estimated.

    ``valves[i]``: valve i is identified; ``knots[i][j]``: knot j of valve i is a free
    parameter (knot 0 never is: K[0] = 0 by definition of the deadband).
    """

    valves: tuple[bool, ...]
    knots: tuple[tuple[bool, ...], ...]

    def n_free(self, i: int) -> int:
        """Number of free knots of valve ``i`` (0 when it is not identified)."""
        return sum(self.knots[i]) if self.valves[i] else 0


def free_from_counts(counts: Sequence[np.ndarray], valves: Sequence[bool], dt: float,
                     settings: EquationErrorSettings) -> FreeSet:
    """The free set: of the valves ``valves``, the knots (from the second on) with at
    least ``knot_seconds_min`` s of informing samples in ``counts`` (per valve and knot;
    sample time ``dt`` s)."""
    n_min = settings.knot_seconds_min / dt
    knots = tuple(tuple(bool(j > 0 and c[j] >= n_min and valves[i]) for j in range(len(c)))
                  for i, c in enumerate(counts))
    return FreeSet(valves=tuple(bool(v and any(k)) for v, k in zip(valves, knots,
                                                                   strict=True)),
                   knots=knots)


def knot_map(grid: Sequence[float], free: Sequence[bool], flat_above: bool = True
             ) -> np.ndarray:
    """Matrix T with ``K = T k_free`` (see the module docstring).

    Parameters
    ----------
    grid : sequence of float
        Opening grid of the table, V above the deadband.
    free : sequence of bool
        Which knots are free, one per grid point.
    flat_above : bool
        Knots above the highest free one are held flat (True) or left out (zero rows).

    Returns
    -------
    numpy.ndarray
        T, shape (len(grid), number of free knots), dimensionless.
    """
    grid = np.asarray(grid, dtype=float)
    idx = [j for j, f in enumerate(free) if f]
    T = np.zeros((len(grid), len(idx)))
    if not idx:
        return T
    for c, j in enumerate(idx):
        T[j, c] = 1.0
    for j in range(1, len(grid)):
        if free[j]:
            continue
        lower = [c for c, jj in enumerate(idx) if jj < j]
        upper = [c for c, jj in enumerate(idx) if jj > j]
        if lower and upper:
            a, b = lower[-1], upper[0]
            ga, gb = grid[idx[a]], grid[idx[b]]
            lam = (grid[j] - ga) / (gb - ga)
            T[j, a], T[j, b] = 1.0 - lam, lam
        elif upper:
            b = upper[0]
            T[j, b] = grid[j] / grid[idx[b]]
        elif flat_above:
            T[j, lower[-1]] = 1.0
    return T


def increment_map(n: int) -> np.ndarray:
    """Lower-triangular ones (n x n): free knots = cumulative sums of increments."""
    return np.tril(np.ones((n, n)))


def fill_table(valve: Valve, K_fit: np.ndarray, free: Sequence[bool],
               identified: bool) -> tuple[float, ...]:
    """The model's table of a valve.

    Parameters
    ----------
    valve : Valve
        The nominal valve.
    K_fit : numpy.ndarray
        Fitted table over the valve's grid, m^3/s/sqrt(Pa).
    free : sequence of bool
        Which knots were free.
    identified : bool
        Whether the valve is identified.

    Returns
    -------
    tuple of float
        ``K_fit`` where informed, nominal above the highest free knot (raised to keep the
        table monotone), nominal everywhere for an unidentified valve; m^3/s/sqrt(Pa).
    """
    if not identified or not any(free):
        return tuple(float(k) for k in valve.K)
    top = max(j for j, f in enumerate(free) if f)
    K = np.array(K_fit, dtype=float)
    for j in range(top + 1, len(K)):
        K[j] = max(float(valve.K[j]), K[j - 1])
    K[0] = 0.0
    return tuple(float(k) for k in np.maximum.accumulate(np.maximum(K, 0.0)))


def top_opening(grid: Sequence[float], free: Sequence[bool]) -> float:
    """Opening above the deadband (V) of the highest free knot (0 if none)."""
    idx = [j for j, f in enumerate(free) if f]
    return float(grid[idx[-1]]) if idx else 0.0


def beyond_identified(x: np.ndarray, dbs: Sequence[float], free: FreeSet, rig: Rig,
                      skip: int | None = None) -> np.ndarray:
    """Samples where an identified valve is open beyond its highest identified knot.

    There the table is not known (it is not identified, and the fit must not assume a
    shape), so these samples are left out of both stages.

    Parameters
    ----------
    x : numpy.ndarray
        Valve openings, shape (5, n), V.
    dbs : sequence of float
        Deadbands, V.
    free : FreeSet
        The free valves and knots.
    rig : Rig
        The rig (opening grids).
    skip : int, optional
        Index of a valve not considered.

    Returns
    -------
    numpy.ndarray of bool
        Shape (n,).
    """
    out = np.zeros(x.shape[1], dtype=bool)
    for i, v in enumerate(rig.valves):
        if i == skip or free.n_free(i) == 0:
            continue
        top = top_opening(v.opening_grid, free.knots[i])
        if top < v.opening_grid[-1]:
            out |= x[i] > dbs[i] + top
    return out


def valid_start(K: Sequence[float], grid: Sequence[float], settings: EquationErrorSettings
                ) -> bool:
    """True if the table rises from its first knot on: ``K[j] >= first_segment_min
    K[j+1]`` for the knots up to ``start_check_v``. A flatter start means the deadband is
    set too low: the table and the deadband trade off, and a table that stays near zero
    for a grid step is the same map with the deadband one step higher."""
    for j in range(1, len(K) - 1):
        if grid[j + 1] > settings.start_check_v:
            break
        if K[j] < settings.first_segment_min * K[j + 1]:
            return False
    return True

"""Stage 1 of identification: equation error on the chamber continuity equations.

With the cylinder as a flow meter (DESIGN.md §5), Eqs. (3)-(4) are linear in
``[1/beta, alpha0, knots]`` for fixed deadbands (alpha0 the entrained air,
:mod:`pvtool.model.fluid`); written with knot *increments* ``d >= 0``
(:mod:`~pvtool.identify.knots`), non-negative monotone tables are a non-negative least
squares problem, solved on the normal equations (:mod:`~pvtool.identify.continuity`).
Every regressor and both sides are filtered by the same Savitzky-Golay filter (a linear
filter applied to an equation that holds at every instant keeps it exact), and the two
equations are weighted by the inverse of their residual standard deviations.

Deadbands: a search per valve (coarse grid of :data:`DB_COARSE` V over
:data:`DB_RANGE` V around the nominal value, then :data:`DB_FINE` V around every local
minimum of the coarse grid), each candidate scored by re-fitting that valve's knots with
the rest fixed, in block-coordinate sweeps: a valve's new deadband comes with its table
refitted for it, each sweep is followed by a joint refit, and the sweeps repeat until no
deadband moves by more than one fine step (at most :data:`DB_SWEEPS`). The residual is not
unimodal in a deadband: a table whose first segment is nearly flat fits almost as well one
grid step lower, and the minimum at the deadband is steep above it, narrower than the
coarse step; refining only the coarse grid's best candidate, or scoring a valve against
the other valves' tables fitted for their previous deadbands, ended one grid step low
(issue 12, the 500 Hz and no-retraction logs). A candidate whose table starts flat (``K[j] <
FIRST_SEGMENT_MIN K[j+1]`` for a knot up to ``START_CHECK_V`` V,
:func:`~pvtool.identify.knots.valid_start`) is rejected: it is nearly the same map with
the deadband a grid step too low. With ``deadbands`` given, the search is skipped and the
tables are fitted for those (stage 2's refits, :mod:`~pvtool.identify.refits`).

Excitation: a knot ``j`` of valve ``i`` is informed by the samples where its basis
weight is at least ``KNOT_WEIGHT_MIN`` and the valve's pressure drop exceeds
``DP_MIN_FACTOR dPt`` (:func:`~pvtool.identify.continuity.knot_samples`); with fewer
than :data:`KNOT_SECONDS_MIN` seconds of such samples, or a relative standard error
(scaled by the square root of the filter window, over which the filtered residuals are
correlated) above :data:`KNOT_REL_STDERR_MAX`, or beyond the valve's range (deadband +
grid point > ``v_max``), the knot is not identified. Unidentified knots between
identified ones follow the linear interpolation of their neighbours, those below the
lowest identified knot the line from 0 to it; those above the highest one keep their
nominal value in the model (raised to the highest identified knot where needed to stay
monotone), and the samples where a valve is open beyond its highest identified knot are
left out of the fits (:func:`~pvtool.identify.knots.beyond_identified`): the table is
not known there, and assuming a shape would bias the deadband and the identified knots.
A valve opened beyond its deadband for less than :data:`VALVE_SECONDS_MIN` s is not
identified at all: it keeps its nominal map and deadband. A deadband is identified only
when its first knot is informed (data just above the deadband); otherwise the nominal
deadband is kept and the table is fitted above it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d

from pvtool.identify.continuity import (
    DP_MIN_FACTOR,
    VALVE_SIGNS,
    NormalEquations,
    Problem,
    Stacked,
    air_of,
    dilate,
    knot_samples,
    nnls_normal,
    standard_errors,
    unpack_solution,
    valve_basis,
)
from pvtool.identify.fit import nrmse_fit
from pvtool.identify.knots import (
    K_SCALE,
    START_CHECK_V,
    FreeSet,
    beyond_identified,
    increment_map,
    knot_map,
    top_opening,
    valid_start,
)
from pvtool.model.params import Rig
from pvtool.model.valves import table_basis

#: Least data (s) that informs an identified knot.
KNOT_SECONDS_MIN = 0.3
#: Largest relative standard error of an identified knot.
KNOT_REL_STDERR_MAX = 0.25
#: Least time (s) a valve must be open beyond its nominal deadband (+0.3 V) to be identified.
VALVE_SECONDS_MIN = 0.5
#: Deadband search: half-range around the nominal value, coarse and fine steps (V).
DB_RANGE = 1.2
DB_COARSE = 0.1
DB_FINE = 0.02
#: Most block-coordinate sweeps of the deadband search (it stops when no deadband moves by
#: more than DB_FINE).
DB_SWEEPS = 4
#: Every how many samples are used while scoring deadband candidates.
DB_STRIDE = 2


@dataclass(frozen=True)
class Stage1Result:
    """Result of the equation-error stage.

    beta (Pa) and its standard error; deadbands (V, per valve); tables K (per valve,
    over the nominal grid, as fitted: the model's tables come from
    :func:`~pvtool.identify.knots.fill_table`);
    K_stderr per knot; the free set; knot_samples per valve and knot; the equation
    weights (1/(m^3/s)); fit % of the two equations on the identification data; which
    deadbands are identified (the others are nominal), and the search's deadbands before
    that rule (V); alpha0 (the entrained air, -) and its standard error.
    """

    beta: float
    beta_stderr: float
    deadbands: tuple[float, ...]
    K: tuple[tuple[float, ...], ...]
    K_stderr: tuple[tuple[float, ...], ...]
    free: FreeSet
    knot_samples: tuple[tuple[int, ...], ...]
    weights: tuple[float, float]
    fit: tuple[float, float]
    deadband_identified: tuple[bool, ...] = (False,) * 5
    deadbands_searched: tuple[float, ...] = ()
    alpha0: float = 0.0
    alpha0_stderr: float = 0.0

    def deadband_estimated(self, i: int) -> bool:
        """Whether valve ``i``'s deadband is an estimate (the valve identified and its
        deadband too), not the nominal value."""
        return bool(self.free.valves[i] and self.deadband_identified[i])


@dataclass(eq=False)
class SearchState:
    """The current values of the deadband search: beta (Pa), the tables (one array per
    valve over its grid, m^3/s/sqrt(Pa)), the deadbands (V) and alpha0 (-)."""

    beta: float
    K: list[np.ndarray]
    dbs: list[float]
    alpha0: float = 0.0


@dataclass(frozen=True, eq=False)
class _DeadbandScan:
    """What scoring the deadband candidates of one valve needs: the valve's openings and
    reg_sqrt of its pressure drop on the padded support ``x_ext``, ``rs_ext``, the
    positions ``pos`` of the scored rows in it, the knot map ``TL`` of the search, and
    the weighted, combined residual of everything else (``comb``, its weight ``g2`` and
    its sum of squares ``rr``)."""

    x_ext: np.ndarray
    rs_ext: np.ndarray
    pos: np.ndarray
    kernel: np.ndarray
    grid: tuple[float, ...]
    TL: np.ndarray
    comb: np.ndarray
    g2: float
    rr: float

    def fit(self, db: float) -> tuple[float, np.ndarray]:
        """Residual sum of squares with deadband ``db`` (V), inf for an invalid start, and
        the valve's table fitted for it (m^3/s/sqrt(Pa))."""
        W = np.vstack(table_basis(self.x_ext - db, self.grid)) * self.rs_ext
        B = convolve1d(W, self.kernel, axis=1, mode="constant")[:, self.pos]
        Rm = (self.TL[1:].T @ B) * K_SCALE
        z, ss = nnls_normal(self.g2 * (Rm @ Rm.T), Rm @ self.comb, self.rr)
        K = self.TL @ z * K_SCALE
        return (ss if valid_start(K, self.grid) else np.inf), K


def _deadband_scan(prob: Problem, i: int, state: SearchState, free: FreeSet, lo_db: float
                   ) -> _DeadbandScan:
    """The scan of valve ``i``'s deadband candidates from ``lo_db`` (V) up, every other
    parameter fixed at ``state``."""
    st, rig = prob.st, prob.rig
    grid = tuple(rig.valves[i].opening_grid)
    beta, K, dbs = state.beta, state.K, state.dbs
    w = np.array(prob.weights)
    sg = np.array(VALVE_SIGNS[i])
    # The same rows for every candidate: beyond-top samples of valve i for the lowest.
    rows = prob.rows[::DB_STRIDE]
    out = beyond_identified(st.x[:, rows], dbs, free, rig, skip=i)
    out |= st.x[i, rows] > lo_db + top_opening(grid, free.knots[i])
    rows = rows[~out]
    # Rows where valve i can be open for some candidate, and the padded support.
    h_w = st.window // 2
    near = dilate(st.x[i] > lo_db, h_w)
    ext = np.flatnonzero(dilate(near, h_w))
    sel_rows = rows[near[rows]]
    pos = np.searchsorted(ext, sel_rows)
    # Residual of everything except valve i on those rows, weighted and combined.
    r = (st.y[:, sel_rows] - st.c_beta[:, sel_rows] / beta
         - st.c_air[:, sel_rows] * state.alpha0)
    for k, vk in enumerate(rig.valves):
        if k != i:
            B = valve_basis(st, k, vk.opening_grid, dbs[k], sel_rows)
            r -= np.array(VALVE_SIGNS[k])[:, None] * (K[k][1:] @ B)
    comb = sum(w[e] ** 2 * sg[e] * r[e] for e in range(2))
    g2 = float(sum(w[e] ** 2 * sg[e] ** 2 for e in range(2)))
    rr = float(sum(w[e] ** 2 * r[e] @ r[e] for e in range(2)))
    # The knots near the edge are all free while searching, so that the start of the
    # table can follow the deadband.
    knots_s = tuple(bool(f or (0 < j and grid[j] <= START_CHECK_V))
                    for j, f in enumerate(free.knots[i]))
    TL = knot_map(grid, knots_s) @ increment_map(sum(knots_s))
    return _DeadbandScan(x_ext=st.x[i, ext], rs_ext=st.rs[i, ext], pos=pos,
                         kernel=st.kernel, grid=grid, TL=TL, comb=comb, g2=g2, rr=rr)


def search_deadband(prob: Problem, i: int, state: SearchState, free: FreeSet, center: float
                     ) -> tuple[float, np.ndarray]:
    """Best deadband (V) of valve ``i`` within :data:`DB_RANGE` V of ``center``, with
    every other parameter fixed at ``state``, and the valve's table fitted for it: a
    coarse grid, then a fine one around each local minimum of the coarse one (the
    residual is not unimodal in the deadband: a table whose first segment is nearly flat
    fits almost as well a grid step lower, and the minimum at the deadband is narrower
    than the coarse step above it)."""
    valve = prob.rig.valves[i]
    lo_db = max(valve.v_min, center - DB_RANGE - DB_COARSE)
    hi_db = min(valve.v_max - valve.opening_grid[1], center + DB_RANGE + DB_COARSE)
    scan = _deadband_scan(prob, i, state, free, lo_db)
    fits: dict[float, tuple[float, np.ndarray]] = {}  # the fine grids share coarse points

    def scores(cands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cands = cands[(cands >= lo_db) & (cands <= hi_db)]
        for c in cands:
            key = round(float(c), 9)
            if key not in fits:
                fits[key] = scan.fit(float(c))
        return cands, np.array([fits[round(float(c), 9)][0] for c in cands])

    coarse, cs = scores(np.arange(center - DB_RANGE, center + DB_RANGE + 1e-9, DB_COARSE))
    if not np.isfinite(cs).any():
        return state.dbs[i], state.K[i]
    padded = np.concatenate([[np.inf], cs, [np.inf]])
    minima = coarse[(cs <= padded[:-2]) & (cs <= padded[2:]) & np.isfinite(cs)]
    best, best_ss = state.dbs[i], np.inf
    for c in minima:
        fine, fs = scores(np.arange(c - DB_COARSE, c + DB_COARSE + 1e-9, DB_FINE))
        j = int(np.argmin(fs))
        if fs[j] < best_ss:
            best, best_ss = float(fine[j]), float(fs[j])
    return best, fits[round(best, 9)][1]


def free_from_counts(counts: list[np.ndarray], valves: Sequence[bool], dt: float
                      ) -> FreeSet:
    """The free set: of the valves ``valves``, the knots (from the second on) with at
    least :data:`KNOT_SECONDS_MIN` s of samples in ``counts`` (sample time ``dt`` s)."""
    n_min = KNOT_SECONDS_MIN / dt
    knots = tuple(tuple(bool(j > 0 and c[j] >= n_min and valves[i]) for j in range(len(c)))
                  for i, c in enumerate(counts))
    return FreeSet(valves=tuple(bool(v and any(k)) for v, k in zip(valves, knots,
                                                                   strict=True)),
                   knots=knots)


def knot_counts(st: Stacked, rig: Rig, dbs: Sequence[float]) -> list[np.ndarray]:
    """Per valve and knot, the samples that inform it with the deadbands ``dbs`` (V;
    :func:`~pvtool.identify.continuity.knot_samples`)."""
    return [knot_samples(st, i, v.opening_grid, dbs[i], rig.dPt, v.v_max)
            for i, v in enumerate(rig.valves)]


def _excited_valves(st: Stacked, rig: Rig) -> list[bool]:
    """Valves opened beyond the nominal deadband (+0.3 V) at a real pressure drop for at
    least :data:`VALVE_SECONDS_MIN` s."""
    valves = []
    for i, v in enumerate(rig.valves):
        opened = st.mask & (st.x[i] > v.deadband + 0.3) & (np.abs(st.dp[i]) >
                                                            DP_MIN_FACTOR * rig.dPt)
        valves.append(bool(opened.sum() * st.dt >= VALVE_SECONDS_MIN))
    return valves


def _equation_weights(prob: Problem, dbs: Sequence[float], free: FreeSet
                      ) -> tuple[float, float]:
    """Weights of the two equations (1/(m^3/s)): the inverse residual spreads of an
    unweighted fit."""
    nm = prob.assemble(dbs, free)
    sol, _ = nnls_normal(nm.G, nm.h, nm.bb)
    res = nm.y - prob.predict(nm, sol)
    sd = np.maximum(res.std(axis=1), 1e-12)
    return (float(1.0 / sd[0]), float(1.0 / sd[1]))


def joint_fit(prob: Problem, dbs: Sequence[float], free: FreeSet
              ) -> tuple[SearchState, NormalEquations, np.ndarray]:
    """The joint fit of beta, alpha0 and every free knot for the deadbands ``dbs`` (V):
    the search's state, the normal equations and their solution."""
    nm = prob.assemble(dbs, free)
    sol, _ = nnls_normal(nm.G, nm.h, nm.bb)
    beta, K = unpack_solution(sol, nm.blocks, prob.rig, prob.beta0)
    return SearchState(beta=beta, K=K, dbs=list(dbs), alpha0=air_of(sol)), nm, sol


def _joint_state(prob: Problem, dbs: Sequence[float], free: FreeSet) -> SearchState:
    """The joint fit's state for the deadbands ``dbs`` (:func:`joint_fit`)."""
    return joint_fit(prob, dbs, free)[0]


def _sweep_deadbands(prob: Problem, nominal: Sequence[float], free: FreeSet
                     ) -> tuple[list[float], FreeSet]:
    """Deadbands (V) by block-coordinate sweeps (each valve's new deadband comes with its
    table refitted for it, so the next valve is scored against a consistent model), each
    sweep followed by the excitation with the new deadbands and a joint refit, until no
    deadband moves by more than one fine step (at most :data:`DB_SWEEPS` sweeps); and the
    free set."""
    st, rig = prob.st, prob.rig
    state = _joint_state(prob, nominal, free)
    for _sweep in range(DB_SWEEPS):
        before = list(state.dbs)
        for i in range(5):
            if free.n_free(i) == 0:
                continue
            db, K_i = search_deadband(prob, i, state, free, nominal[i])
            state.dbs[i] = db
            state.K[i] = K_i
        free = free_from_counts(knot_counts(st, rig, state.dbs), free.valves, st.dt)
        state = _joint_state(prob, state.dbs, free)
        if max(abs(a - b) for a, b in zip(before, state.dbs, strict=True)) < 1.5 * DB_FINE:
            break
    return state.dbs, free


def _informed_deadbands(st: Stacked, rig: Rig, dbs: list[float], nominal: Sequence[float],
                        free: FreeSet) -> tuple[list[bool], list[np.ndarray], FreeSet]:
    """A deadband is identified only with data just above it (its first knot informed);
    the others are set back to ``nominal`` in ``dbs``. Returns which are identified, the
    knot sample counts and the free set with the final deadbands."""
    counts = knot_counts(st, rig, dbs)
    n_min = KNOT_SECONDS_MIN / st.dt
    db_ident = [bool(free.n_free(i) > 0 and counts[i][1] >= n_min) for i in range(5)]
    for i in range(5):
        if not db_ident[i]:
            dbs[i] = nominal[i]
    counts = knot_counts(st, rig, dbs)
    return db_ident, counts, free_from_counts(counts, free.valves, st.dt)


@dataclass(frozen=True, eq=False)
class _Fit:
    """The final joint fit: normal equations, solution, beta (Pa), tables K and the
    standard errors of beta and of every knot, for the free set ``free``; alpha0 (-) and
    its standard error."""

    nm: NormalEquations
    sol: np.ndarray
    beta: float
    K: list[np.ndarray]
    beta_se: float
    ses: list[np.ndarray]
    free: FreeSet
    alpha0: float = 0.0
    alpha0_se: float = 0.0


def _significant_fit(prob: Problem, dbs: Sequence[float], free: FreeSet) -> _Fit:
    """Refit, dropping the knots whose relative standard error exceeds
    :data:`KNOT_REL_STDERR_MAX` (up to three rounds). The filtered residuals are
    correlated over the filter window: the standard errors of white-noise theory are too
    small by ~sqrt(window)."""
    rig = prob.rig
    inflate = math.sqrt(prob.st.window)
    for _ in range(3):
        nm = prob.assemble(dbs, free)
        sol, ss = nnls_normal(nm.G, nm.h, nm.bb)
        beta, K = unpack_solution(sol, nm.blocks, rig, prob.beta0)
        beta_se, ses, air_se = standard_errors(nm, sol, ss, rig, prob.beta0)
        fit = _Fit(nm=nm, sol=sol, beta=beta, K=K, beta_se=beta_se, ses=ses, free=free,
                   alpha0=air_of(sol), alpha0_se=air_se)
        knots = []
        changed = False
        for i in range(5):
            row = []
            for j, f in enumerate(free.knots[i]):
                ok = f and K[i][j] > 0 and ses[i][j] * inflate <= KNOT_REL_STDERR_MAX * K[i][j]
                changed |= ok != f
                row.append(ok)
            knots.append(tuple(row))
        if not changed:
            break
        free = FreeSet(valves=tuple(bool(v and any(k)) for v, k in zip(free.valves, knots,
                                                                       strict=True)),
                       knots=tuple(knots))
    return dataclasses.replace(fit, free=free)


def equation_error(st: Stacked, rig: Rig, deadbands: Sequence[float] | None = None
                   ) -> Stage1Result:
    """Run stage 1 on stacked logs (see module docstring).

    Parameters
    ----------
    st : Stacked
        The identification logs (:func:`stack`).
    rig : Rig
        The nominal rig (grids, nominal tables and deadbands, ``dPt``).
    deadbands : sequence of float, optional
        Deadbands (V) to fit the tables for instead of searching them (the rule of the
        module docstring on which are identified still applies).

    Returns
    -------
    Stage1Result
        beta (Pa), deadbands (V), tables (m^3/s/sqrt(Pa)), their standard errors and the
        free set.
    """
    nominal = [float(v.deadband) for v in rig.valves]
    free = free_from_counts(knot_counts(st, rig, nominal), _excited_valves(st, rig), st.dt)
    prob = Problem(st, rig, (1.0, 1.0))
    prob.weights = _equation_weights(prob, nominal, free)
    if deadbands is None:
        dbs, free = _sweep_deadbands(prob, nominal, free)
    else:
        dbs = [float(d) for d in deadbands]
        free = free_from_counts(knot_counts(st, rig, dbs), free.valves, st.dt)
    searched = tuple(float(d) for d in dbs)
    db_ident, counts, free = _informed_deadbands(st, rig, dbs, nominal, free)
    fit = _significant_fit(prob, dbs, free)
    K, ses = fit.K, fit.ses
    for i in range(5):
        if fit.free.n_free(i) == 0:
            dbs[i] = nominal[i]
            db_ident[i] = False
            K[i] = np.asarray(rig.valves[i].K, dtype=float)
            ses[i] = np.zeros(len(K[i]))
    yhat = prob.predict(fit.nm, fit.sol)
    fits = (nrmse_fit(fit.nm.y[0], yhat[0]), nrmse_fit(fit.nm.y[1], yhat[1]))
    return Stage1Result(
        beta=float(fit.beta), beta_stderr=fit.beta_se,
        deadbands=tuple(float(d) for d in dbs),
        K=tuple(tuple(float(k) for k in Ki) for Ki in K),
        K_stderr=tuple(tuple(float(s) for s in si) for si in ses), free=fit.free,
        knot_samples=tuple(tuple(int(c) for c in ci) for ci in counts),
        weights=prob.weights, fit=fits, deadband_identified=tuple(db_ident),
        deadbands_searched=searched, alpha0=fit.alpha0, alpha0_stderr=fit.alpha0_se)

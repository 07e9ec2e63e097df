"""Stage 1's deadbands: the search, and its check against the joint fit.

For fixed deadbands the chamber equations are a linear problem
(:class:`~pvtool.identify.estimation.continuity.Problem`); the deadbands themselves are
found by a search per valve (:func:`search_deadband`): a coarse grid of ``db_coarse`` V
over ``db_range`` V around the nominal value, then ``db_fine`` V around every local minimum
of the coarse grid, each candidate scored by refitting that valve's knots with the rest
fixed. The residual is not unimodal in a deadband: a table whose first segment is nearly
flat fits almost as well one grid step lower, and the minimum at the deadband is steep
above it, narrower than the coarse step; so every local minimum is refined, and a
candidate whose table starts flat (:func:`~pvtool.identify.estimation.knots.valid_start`)
is rejected: it is nearly the same map with the deadband a grid step too low.

:func:`sweep_deadbands` runs the search in block-coordinate sweeps: a valve's new
deadband comes with its table refitted for it, so the next valve is scored against a
consistent model; each sweep is followed by the excitation with the new deadbands and a
joint refit, until no deadband moves by more than one fine step (at most ``db_sweeps``).

The sweeps score each valve against tables refitted one valve at a time, and stop when a
sweep moves nothing; that end need not be where each valve's search, scored against the
joint fit of all tables and beta, would stay (on the 20 s synthetic logs of the coverage
benchmark it was not on 8 of 12 seeds, and the deadbands the joint fit preferred were
mostly the truth's). :func:`joint_check` moves the deadbands there, one valve at a time,
where the joint fit's table starts as the search requires and its residual on the rows
both fits use is lower. On a log with few data it can also move a deadband away from the
truth, so it gives stage 2 another start, not a replacement
(:mod:`~pvtool.identify.estimation.starts`). Settings:
:class:`~pvtool.identify.settings.EquationErrorSettings`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d

from pvtool.identify.estimation.continuity import (
    VALVE_SIGNS,
    NormalEquations,
    Problem,
    air_of,
    dilate,
    knot_counts,
    nnls_normal,
    unpack_solution,
    valve_basis,
)
from pvtool.identify.estimation.knots import (
    K_SCALE,
    FreeSet,
    beyond_identified,
    free_from_counts,
    increment_map,
    knot_map,
    top_opening,
    valid_start,
)
from pvtool.identify.settings import EquationErrorSettings
from pvtool.model.valves import table_basis_rows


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
    settings: EquationErrorSettings

    def fit(self, db: float) -> tuple[float, np.ndarray]:
        """Residual sum of squares with deadband ``db`` (V), inf for an invalid start, and
        the valve's table fitted for it (m^3/s/sqrt(Pa))."""
        W = table_basis_rows(self.x_ext - db, self.grid)
        W *= self.rs_ext
        B = convolve1d(W, self.kernel, axis=1, mode="constant")[:, self.pos]
        Rm = (self.TL[1:].T @ B) * K_SCALE
        z, ss = nnls_normal(self.g2 * (Rm @ Rm.T), Rm @ self.comb, self.rr)
        K = self.TL @ z * K_SCALE
        return (ss if valid_start(K, self.grid, self.settings) else np.inf), K


def _deadband_scan(prob: Problem, i: int, state: SearchState, free: FreeSet, lo_db: float
                   ) -> _DeadbandScan:
    """The scan of valve ``i``'s deadband candidates from ``lo_db`` (V) up, every other
    parameter fixed at ``state``."""
    st, rig, s = prob.st, prob.rig, prob.settings
    grid = tuple(rig.valves[i].opening_grid)
    beta, K, dbs = state.beta, state.K, state.dbs
    w = np.array(prob.weights)
    sg = np.array(VALVE_SIGNS[i])
    # The same rows for every candidate: beyond-top samples of valve i for the lowest.
    rows = prob.rows[::s.db_stride]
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
    knots_s = tuple(bool(f or (0 < j and grid[j] <= s.start_check_v))
                    for j, f in enumerate(free.knots[i]))
    TL = knot_map(grid, knots_s) @ increment_map(sum(knots_s))
    return _DeadbandScan(x_ext=st.x[i, ext], rs_ext=st.rs[i, ext], pos=pos,
                         kernel=st.kernel, grid=grid, TL=TL, comb=comb, g2=g2, rr=rr,
                         settings=s)


def search_deadband(prob: Problem, i: int, state: SearchState, free: FreeSet, center: float
                    ) -> tuple[float, np.ndarray]:
    """Best deadband (V) of valve ``i`` within ``db_range`` V of ``center``, with every
    other parameter fixed at ``state``, and the valve's table fitted for it: a coarse
    grid, then a fine one around each local minimum of the coarse one (module
    docstring)."""
    s = prob.settings
    valve = prob.rig.valves[i]
    lo_db = max(valve.v_min, center - s.db_range - s.db_coarse)
    hi_db = min(valve.v_max - valve.opening_grid[1], center + s.db_range + s.db_coarse)
    scan = _deadband_scan(prob, i, state, free, lo_db)
    fits: dict[float, tuple[float, np.ndarray]] = {}  # the fine grids share coarse points

    def scores(cands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cands = cands[(cands >= lo_db) & (cands <= hi_db)]
        for c in cands:
            key = round(float(c), 9)
            if key not in fits:
                fits[key] = scan.fit(float(c))
        return cands, np.array([fits[round(float(c), 9)][0] for c in cands])

    coarse, cs = scores(np.arange(center - s.db_range, center + s.db_range + 1e-9,
                                  s.db_coarse))
    if not np.isfinite(cs).any():
        return state.dbs[i], state.K[i]
    padded = np.concatenate([[np.inf], cs, [np.inf]])
    minima = coarse[(cs <= padded[:-2]) & (cs <= padded[2:]) & np.isfinite(cs)]
    best, best_ss = state.dbs[i], np.inf
    for c in minima:
        fine, fs = scores(np.arange(c - s.db_coarse, c + s.db_coarse + 1e-9, s.db_fine))
        j = int(np.argmin(fs))
        if fs[j] < best_ss:
            best, best_ss = float(fine[j]), float(fs[j])
    return best, fits[round(best, 9)][1]


def joint_fit(prob: Problem, dbs: Sequence[float], free: FreeSet
              ) -> tuple[SearchState, NormalEquations, np.ndarray]:
    """The joint fit of beta, alpha0 and every free knot for the deadbands ``dbs`` (V):
    the search's state, the normal equations and their solution."""
    nm = prob.assemble(dbs, free)
    sol, _ = nnls_normal(nm.G, nm.h, nm.bb)
    beta, K = unpack_solution(sol, nm.blocks, prob.rig, prob.beta0)
    return SearchState(beta=beta, K=K, dbs=list(dbs), alpha0=air_of(sol)), nm, sol


def _free_set(prob: Problem, dbs: Sequence[float], valves: Sequence[bool]) -> FreeSet:
    """The free set of the valves ``valves`` with the deadbands ``dbs``."""
    st = prob.st
    return free_from_counts(knot_counts(st, prob.rig, dbs, prob.settings), valves, st.dt,
                            prob.settings)


def _moved(a: Sequence[float], b: Sequence[float], fine: float) -> bool:
    """Whether a deadband of ``b`` is more than one fine step from ``a``'s."""
    return max(abs(x - y) for x, y in zip(a, b, strict=True)) >= 1.5 * fine


def sweep_deadbands(prob: Problem, nominal: Sequence[float], free: FreeSet
                    ) -> tuple[list[float], FreeSet]:
    """The deadbands (V) by block-coordinate sweeps from ``nominal`` (module docstring),
    and the free set with them."""
    state = joint_fit(prob, nominal, free)[0]
    for _sweep in range(prob.settings.db_sweeps):
        before = list(state.dbs)
        for i in range(5):
            if free.n_free(i) == 0:
                continue
            db, K_i = search_deadband(prob, i, state, free, nominal[i])
            state.dbs[i] = db
            state.K[i] = K_i
        free = _free_set(prob, state.dbs, free.valves)
        state = joint_fit(prob, state.dbs, free)[0]
        if not _moved(before, state.dbs, prob.settings.db_fine):
            break
    return state.dbs, free


def _row_squares(prob: Problem, dbs: Sequence[float], free: FreeSet
                 ) -> tuple[SearchState, tuple[np.ndarray, np.ndarray]]:
    """The joint fit, the rows it uses (they depend on the deadbands and the free set) and
    each one's weighted squared residual, summed over the two equations."""
    state, nm, sol = joint_fit(prob, dbs, free)
    w = np.array(prob.weights)[:, None]
    return state, (nm.rows, np.sum((w * (nm.y - prob.predict(nm, sol))) ** 2, axis=0))


def _lower_on_common_rows(a: tuple[np.ndarray, np.ndarray],
                          b: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether fit ``b``'s residual is lower than ``a``'s on the rows both use."""
    common = np.intersect1d(a[0], b[0])
    return bool(b[1][np.searchsorted(b[0], common)].sum()
                < a[1][np.searchsorted(a[0], common)].sum())


def joint_check(prob: Problem, searched: Sequence[float], valves: Sequence[bool]
                ) -> tuple[float, ...] | None:
    """The searched deadbands ``searched`` (V) moved, one valve at a time, to each valve's
    best candidate scored against the joint fit, where the joint fit's table starts as
    the search requires and its residual is lower on the rows both fits use, until none
    moves (at most ``db_sweeps`` rounds; module docstring). ``valves``: the valves stage 1
    identifies. None if no deadband moves."""
    s = prob.settings
    rig = prob.rig
    dbs = [float(d) for d in searched]
    nominal = [float(v.deadband) for v in rig.valves]
    free = _free_set(prob, dbs, valves)
    state, cur = _row_squares(prob, dbs, free)
    for _round in range(s.db_sweeps):
        moved = False
        for i in range(5):
            if free.n_free(i) == 0:
                continue
            db, _ = search_deadband(prob, i, state, free, nominal[i])
            if abs(db - state.dbs[i]) < 1.5 * s.db_fine:
                continue
            cand_dbs = [*state.dbs[:i], db, *state.dbs[i + 1:]]
            free_c = _free_set(prob, cand_dbs, free.valves)
            state_c, cand = _row_squares(prob, cand_dbs, free_c)
            if (valid_start(state_c.K[i], rig.valves[i].opening_grid, s)
                    and _lower_on_common_rows(cur, cand)):
                state, free, cur, moved = state_c, free_c, cand, True
        if not moved:
            break
    if not _moved(dbs, state.dbs, s.db_fine):
        return None  # the search's own end: stage 1 as it is
    return tuple(float(d) for d in state.dbs)

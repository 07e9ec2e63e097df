"""A check of stage 1's deadbands against its joint fit.

Stage 1's deadband search (:mod:`~pvtool.identify.equation_error`) sweeps the valves one
at a time, each scored against the others' tables refitted one valve at a time, and stops
when a sweep moves no deadband. That end need not be where each valve's search, scored
against the joint fit of all tables and beta, would stay: on the 20 s synthetic logs of
the coverage benchmark it was not on 8 of 12 seeds, on each of them the joint fit's
residual was lower for at least one of the moves, and the new deadbands were mostly the
truth's (v2 1.92 -> 2.36 V, v5 1.90 -> 2.24 V, truth 2.35, 2.25 V).
:func:`polished_deadbands` moves the deadbands there, one valve at a time, where the joint
fit's table starts as the search requires and its residual on the rows both fits use is
lower. On a log with few data it can also move a deadband away from the truth (the 8 s log
of tests/identify/test_twostep.py), so it gives a second start, not a replacement; stage 2
decides (:mod:`~pvtool.identify.refits`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pvtool.identify.continuity import Problem, Stacked
from pvtool.identify.equation_error import (
    DB_FINE,
    DB_SWEEPS,
    SearchState,
    Stage1Result,
    free_from_counts,
    joint_fit,
    knot_counts,
    search_deadband,
)
from pvtool.identify.knots import FreeSet, valid_start
from pvtool.model.params import Rig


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


def _polish(prob: Problem, nominal: Sequence[float], free: FreeSet,
            start: tuple[SearchState, tuple[np.ndarray, np.ndarray]]
            ) -> tuple[list[float], FreeSet]:
    """The sweeps' deadbands moved, one valve at a time, to each valve's best candidate
    scored against the joint fit (not against tables refitted one valve at a time, which
    the sweeps score against and can stop at) where the joint fit's table starts as the
    search requires (:func:`~pvtool.identify.knots.valid_start`) and its residual is lower
    on the rows both fits use, until none moves (at most :data:`DB_SWEEPS` rounds);
    ``start``: the joint fit to start from (:func:`_row_squares`)."""
    st, rig = prob.st, prob.rig
    state, cur = start
    for _round in range(DB_SWEEPS):
        moved = False
        for i in range(5):
            if free.n_free(i) == 0:
                continue
            db, _ = search_deadband(prob, i, state, free, nominal[i])
            if abs(db - state.dbs[i]) < 1.5 * DB_FINE:
                continue
            dbs = [*state.dbs[:i], db, *state.dbs[i + 1:]]
            free_c = free_from_counts(knot_counts(st, rig, dbs), free.valves, st.dt)
            state_c, cand = _row_squares(prob, dbs, free_c)
            if (valid_start(state_c.K[i], rig.valves[i].opening_grid)
                    and _lower_on_common_rows(cur, cand)):
                state, free, cur, moved = state_c, free_c, cand, True
        if not moved:
            break
    return state.dbs, free


def polished_deadbands(st: Stacked, rig: Rig, s1: Stage1Result) -> tuple[float, ...] | None:
    """Stage 1's deadbands moved to where its joint fit is lower (module docstring).

    Parameters
    ----------
    st : Stacked
        The identification logs stage 1 fitted.
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        Stage 1's result.

    Returns
    -------
    tuple of float or None
        The deadbands (V), for :func:`~pvtool.identify.equation_error.equation_error`'s
        ``deadbands``; None if none moves.
    """
    prob = Problem(st, rig, s1.weights)
    dbs = [float(d) for d in (s1.deadbands_searched or s1.deadbands)]
    free = free_from_counts(knot_counts(st, rig, dbs), s1.free.valves, st.dt)
    nominal = [float(v.deadband) for v in rig.valves]
    out, _ = _polish(prob, nominal, free, _row_squares(prob, dbs, free))
    if max(abs(a - b) for a, b in zip(out, dbs, strict=True)) < 1.5 * DB_FINE:
        return None  # the search's own end: stage 1 as it is
    return tuple(float(d) for d in out)

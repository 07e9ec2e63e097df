"""Stage 1 of identification: equation error on the chamber continuity equations.

With the cylinder as a flow meter (docs/identification.md, "Stage 1: equation error"),
Eqs. (3)-(4) are linear in ``[1/beta, alpha0, knots]`` for fixed deadbands (alpha0 the
entrained air, :mod:`pvtool.model.fluid`); written with knot *increments* ``d >= 0``
(:mod:`~pvtool.identify.estimation.knots`), non-negative monotone tables are a
non-negative least squares problem, solved on the normal equations
(:mod:`~pvtool.identify.estimation.continuity`). Every regressor and both sides are
filtered by the same Savitzky-Golay filter (a linear filter applied to an equation that
holds at every instant keeps it exact), and the two equations are weighted by the
inverse of their residual standard deviations. The deadbands are searched
(:mod:`~pvtool.identify.estimation.deadbands`), or given (another start of stage 2,
:mod:`~pvtool.identify.estimation.starts`).

Excitation (settings: :class:`~pvtool.identify.settings.EquationErrorSettings`): a knot
``j`` of valve ``i`` is informed by the samples where its basis weight is at least
``knot_weight_min`` and the valve's pressure drop exceeds ``dp_min_factor dPt``
(:func:`~pvtool.identify.estimation.continuity.knot_samples`); with fewer than
``knot_seconds_min`` seconds of such samples, or a relative standard error (scaled by the
square root of the filter window, over which the filtered residuals are correlated)
above ``knot_rel_stderr_max``, or beyond the valve's range (deadband + grid point >
``v_max``), the knot is not identified. Unidentified knots between identified ones
follow the linear interpolation of their neighbours, those below the lowest identified
knot the line from 0 to it; those above the highest one keep their nominal value in the
model (raised to the highest identified knot where needed to stay monotone), and the
samples where a valve is open beyond its highest identified knot are left out of the
fits (:func:`~pvtool.identify.estimation.knots.beyond_identified`): the table is not
known there, and assuming a shape would bias the deadband and the identified knots. A
valve opened beyond its deadband for less than ``valve_seconds_min`` s is not identified
at all: it keeps its nominal map and deadband. A deadband is identified only when its
first knot is informed (data just above the deadband); otherwise the nominal deadband is
kept and the table is fitted above it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.identify.estimation.continuity import (
    NormalEquations,
    Problem,
    Stacked,
    air_of,
    knot_counts,
    nnls_normal,
    standard_errors,
    unpack_solution,
)
from pvtool.identify.estimation.deadbands import sweep_deadbands
from pvtool.identify.estimation.knots import FreeSet, free_from_counts
from pvtool.identify.evaluation.nrmse import nrmse_fit
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.settings import EquationErrorSettings
from pvtool.model.params import Rig


@dataclass(frozen=True)
class Stage1Result:
    """Result of the equation-error stage.

    ``params``: beta (Pa), alpha0 (-), the deadbands (V; nominal where not identified)
    and the tables as fitted over each valve's grid (m^3/s/sqrt(Pa); the model's tables
    come from :func:`~pvtool.identify.estimation.knots.fill_table`); the free set; the
    informing samples per valve and knot; the equation weights (1/(m^3/s)); the fit % of
    the two equations on the identification data; which deadbands are identified (the
    others are nominal), and the search's deadbands before that rule (V).
    """

    params: ParameterSet[float]
    free: FreeSet
    knot_samples: tuple[tuple[int, ...], ...]
    weights: tuple[float, float]
    fit: tuple[float, float]
    deadband_identified: tuple[bool, ...]
    deadbands_searched: tuple[float, ...]

    def deadband_estimated(self, i: int) -> bool:
        """Whether valve ``i``'s deadband is an estimate (the valve identified and its
        deadband too), not the nominal value."""
        return bool(self.free.valves[i] and self.deadband_identified[i])


def _excited_valves(st: Stacked, rig: Rig, s: EquationErrorSettings) -> list[bool]:
    """Valves opened beyond the nominal deadband (+0.3 V) at a real pressure drop for at
    least ``valve_seconds_min`` s."""
    valves = []
    for i, v in enumerate(rig.valves):
        opened = st.mask & (st.x[i] > v.deadband + 0.3) & (np.abs(st.dp[i]) >
                                                            s.dp_min_factor * rig.dPt)
        valves.append(bool(opened.sum() * st.dt >= s.valve_seconds_min))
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


def _informed_deadbands(prob: Problem, dbs: list[float], nominal: Sequence[float],
                        free: FreeSet) -> tuple[list[bool], list[np.ndarray], FreeSet]:
    """A deadband is identified only with data just above it (its first knot informed);
    the others are set back to ``nominal`` in ``dbs``. Returns which are identified, the
    knot sample counts and the free set with the final deadbands."""
    st, rig, s = prob.st, prob.rig, prob.settings
    counts = knot_counts(st, rig, dbs, s)
    n_min = s.knot_seconds_min / st.dt
    db_ident = [bool(free.n_free(i) > 0 and counts[i][1] >= n_min) for i in range(5)]
    for i in range(5):
        if not db_ident[i]:
            dbs[i] = nominal[i]
    counts = knot_counts(st, rig, dbs, s)
    return db_ident, counts, free_from_counts(counts, free.valves, st.dt, s)


@dataclass(frozen=True, eq=False)
class _Fit:
    """The final joint fit: normal equations, solution, beta (Pa), tables K and the
    standard errors of every knot (white-noise theory, for the significance rule), for
    the free set ``free``; alpha0 (-)."""

    nm: NormalEquations
    sol: np.ndarray
    beta: float
    K: list[np.ndarray]
    ses: list[np.ndarray]
    free: FreeSet
    alpha0: float


def _significant_fit(prob: Problem, dbs: Sequence[float], free: FreeSet) -> _Fit:
    """Refit, dropping the knots whose relative standard error exceeds
    ``knot_rel_stderr_max`` (up to three rounds). The filtered residuals are correlated
    over the filter window: the standard errors of white-noise theory are too small by
    ~sqrt(window)."""
    rig = prob.rig
    inflate = math.sqrt(prob.st.window)
    rel_max = prob.settings.knot_rel_stderr_max
    for _ in range(3):
        nm = prob.assemble(dbs, free)
        sol, ss = nnls_normal(nm.G, nm.h, nm.bb)
        beta, K = unpack_solution(sol, nm.blocks, rig, prob.beta0)
        _, ses, _ = standard_errors(nm, sol, ss, rig, prob.beta0)
        fit = _Fit(nm=nm, sol=sol, beta=beta, K=K, ses=ses, free=free, alpha0=air_of(sol))
        knots = []
        changed = False
        for i in range(5):
            row = []
            for j, f in enumerate(free.knots[i]):
                ok = f and K[i][j] > 0 and ses[i][j] * inflate <= rel_max * K[i][j]
                changed |= ok != f
                row.append(ok)
            knots.append(tuple(row))
        if not changed:
            break
        free = FreeSet(valves=tuple(bool(v and any(k)) for v, k in zip(free.valves, knots,
                                                                       strict=True)),
                       knots=tuple(knots))
    return dataclasses.replace(fit, free=free)


def equation_error(st: Stacked, rig: Rig, settings: EquationErrorSettings,
                   deadbands: Sequence[float] | None = None) -> Stage1Result:
    """Run stage 1 on stacked logs (see module docstring).

    Parameters
    ----------
    st : Stacked
        The identification logs (:func:`~pvtool.identify.estimation.continuity.stack`).
    rig : Rig
        The nominal rig (grids, nominal tables and deadbands, ``dPt``).
    settings : EquationErrorSettings
        Stage 1's settings.
    deadbands : sequence of float, optional
        Deadbands (V) to fit the tables for instead of searching them (the rule of the
        module docstring on which are identified still applies).

    Returns
    -------
    Stage1Result
        beta (Pa), alpha0 (-), deadbands (V), tables (m^3/s/sqrt(Pa)) and the free set.
    """
    nominal = [float(v.deadband) for v in rig.valves]
    free = free_from_counts(knot_counts(st, rig, nominal, settings),
                            _excited_valves(st, rig, settings), st.dt, settings)
    prob = Problem(st, rig, (1.0, 1.0), settings)
    prob.weights = _equation_weights(prob, nominal, free)
    if deadbands is None:
        dbs, free = sweep_deadbands(prob, nominal, free)
    else:
        dbs = [float(d) for d in deadbands]
        free = free_from_counts(knot_counts(st, rig, dbs, settings), free.valves, st.dt,
                                settings)
    searched = tuple(float(d) for d in dbs)
    db_ident, counts, free = _informed_deadbands(prob, dbs, nominal, free)
    fit = _significant_fit(prob, dbs, free)
    K = fit.K
    for i in range(5):
        if fit.free.n_free(i) == 0:
            dbs[i] = nominal[i]
            db_ident[i] = False
            K[i] = np.asarray(rig.valves[i].K, dtype=float)
    yhat = prob.predict(fit.nm, fit.sol)
    fits = (nrmse_fit(fit.nm.y[0], yhat[0]), nrmse_fit(fit.nm.y[1], yhat[1]))
    params = ParameterSet(beta=float(fit.beta), alpha0=float(fit.alpha0),
                          deadbands=tuple(float(d) for d in dbs),
                          K=tuple(tuple(float(k) for k in Ki) for Ki in K))
    return Stage1Result(
        params=params, free=fit.free,
        knot_samples=tuple(tuple(int(c) for c in ci) for ci in counts),
        weights=prob.weights, fit=fits, deadband_identified=tuple(db_ident),
        deadbands_searched=searched)

"""Stage 1's covariance: the uncertainty of the values stage 2 keeps from stage 1.

Stage 2 keeps the parameters it hardly determines at their stage-1 values
(:func:`~pvtool.identify.estimation.shooting.determined`); their uncertainty, and what it
does to the free parameters (:mod:`~pvtool.identify.uncertainty.twostep`), is stage 1's.
:func:`stage1_covariance` is stage 1's own estimate linearised at its solution: the
Gauss-Newton matrix of the weighted equation errors in ``[beta0/beta,
alpha0/AIR_SCALE, knot increments, identified deadbands]`` (the deadband columns by a
central difference of the filtered regressors, step ``db_step``) and a Newey-West
sandwich over the per-sample scores (Bartlett kernel, the bandwidth ``hac_s`` of stage
2's sandwich: the filtered residuals are correlated over the Savitzky-Golay window and
the model error longer, :func:`~pvtool.identify.uncertainty.sandwich.bartlett_meat`).
Stage 1's own standard errors are those of white-noise theory, and it has none for the
deadbands (found by a grid search), hence this covariance.

A deadband stage 1 does not identify (too little data just above it) stays at its
nominal value, often 0.1-0.35 V off, and the valve's knots are fitted relative to it:
with that value exact, 8-12 % of those knots' intervals covered the truth on synthetic
logs. It is treated as a frozen value of standard deviation ``nominal_deadband_sd`` (the
design range, not fitted to any coverage; :func:`nominal_deadbands`), and the values
stage 1 fitted for it move with it: ``D = d theta1 / d db`` (:func:`_jacobian`,
:func:`bounded_response`) gives them ``D s^2 D^T`` and ``D s^2`` with the deadband
(:func:`frozen_covariance`). Stage 1's own covariance is multiplied by
:func:`discrepancy_scale`: its sandwich sees the scatter of its residuals, not its
deterministic error on the excitation, which its differences from stage 2 show. Valves
stage 1 did not identify at all and the knots above the highest identified one stay
exact: they are not fitted, and the samples that reach them are left out.

Not included: the cross term of the two stages' scores (both stages use the same
samples), which needs the stage-1 sample scores aligned with stage 2's shooting
intervals; its sign is not known in advance (docs/identification.md, "Coverage on
synthetic logs", measures what the correction does without it).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from pvtool.identify.estimation.continuity import (
    N_HEAD,
    VALVE_SIGNS,
    Problem,
    Stacked,
    nnls_normal,
    valve_basis,
)
from pvtool.identify.estimation.equation_error import Stage1Result
from pvtool.identify.estimation.knots import K_SCALE
from pvtool.identify.estimation.pressure_model import Layout
from pvtool.identify.estimation.shooting import (
    AIR,
    BETA,
    DEADBAND,
    KNOT_INCREMENT,
    Parametrisation,
)
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty.sandwich import bartlett_meat
from pvtool.identify.uncertainty.twostep import held_solve
from pvtool.model.params import Rig


def _jacobian(prob: Problem, s1: Stage1Result, db_step: float
              ) -> tuple[np.ndarray, np.ndarray, list, np.ndarray, np.ndarray]:
    """Weighted residuals (2 m,) and their Jacobian (2 m, n1) of stage 1 at its solution
    in ``[u, u_air, increments (block order), identified deadbands (valve order)]``, the blocks,
    the solution, and ``(dJ/d db)^T r - J^T J_db`` (n1, k) for the deadbands stage 1 left
    nominal on the valves it fits (:func:`nominal_deadbands`' order): differentiating the
    normal equations ``J^T r = 0``, ``d theta1 / d db = H^-1`` times it (the residuals are
    not small, so their curvature term stays); rows interleaved as (equation 0, equation
    1) per sample. The deadband columns are central differences of the filtered
    regressors with the step ``db_step`` V."""
    nm = prob.assemble(s1.params.deadbands, s1.free)
    sol, _ = nnls_normal(nm.G, nm.h, nm.bb)
    st, rig = prob.st, prob.rig
    w = np.array(prob.weights)
    res = (nm.y - prob.predict(nm, sol)) * w[:, None]
    cols = [hd * w[:, None] for hd in prob.heads(nm.rows)]
    for i, _, _ in nm.blocks:
        sg = np.array(VALVE_SIGNS[i])[:, None, None] * w[:, None, None]
        cols.extend(list(np.moveaxis(sg * nm.R[i][None], 1, 0)))
    nominal = []
    for i, c, TL in nm.blocks:
        grid = rig.valves[i].opening_grid
        k = TL[1:] @ sol[c:c + TL.shape[1]] * K_SCALE
        db = s1.params.deadbands[i]
        dB = (valve_basis(st, i, grid, db + db_step, nm.rows)
              - valve_basis(st, i, grid, db - db_step, nm.rows)) / (2.0 * db_step)
        sg = np.array(VALVE_SIGNS[i])[:, None] * w[:, None]
        col = sg * (k @ dB)[None]
        if s1.deadband_identified[i]:
            cols.append(col)
        else:  # (dJ/d db)^T r: only the valve's own increment columns depend on db
            nominal.append((col, c, (TL[1:].T @ dB) @ (sg * res).sum(axis=0) * K_SCALE))
    J = np.stack([c.T.reshape(-1) for c in cols], axis=1)  # (m, 2) rows -> (2 m,)
    rhs = np.zeros((J.shape[1], len(nominal)))
    for j, (col, c, g) in enumerate(nominal):
        rhs[:, j] = -(J.T @ col.T.reshape(-1))
        rhs[c:c + g.size, j] += g
    return res.T.reshape(-1), J, list(nm.blocks), sol, rhs


def bounded_response(JtJ: np.ndarray, sol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``d theta1 / d db`` (n1, k) from stage 1's normal matrix ``JtJ`` and
    :func:`_jacobian`'s ``rhs``, with the values its non-negative least squares holds at
    0 (``sol``, the first ``sol.size`` columns; the deadband columns after them are
    unbounded) held there: a deadband moved by a little leaves such a value at its bound,
    so it does not move, and the others respond with it fixed."""
    held = np.zeros(JtJ.shape[0], dtype=bool)
    held[:sol.size] = sol <= 0.0
    return held_solve(JtJ, rhs, held)


def stage1_covariance(st: Stacked, rig: Rig, s1: Stage1Result, par: Parametrisation,
                      settings: IdentifySettings) -> tuple[np.ndarray, np.ndarray]:
    """Stage 1's covariance of stage 2's free parameters (see module docstring).

    Parameters
    ----------
    st : Stacked
        The identification logs (as stage 1 had them).
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        The equation-error result.
    par : Parametrisation
        Stage 2's parametrisation before any parameter is frozen.
    settings : IdentifySettings
        Stage 1's settings, the Bartlett bandwidth over the samples' scores
        (``hac_s``) and the deadbands' difference step (``db_step``).

    Returns
    -------
    numpy.ndarray
        Covariance (n, n) in the units of ``par``'s ``theta`` (relative beta, V, units of
        :data:`~pvtool.identify.estimation.knots.K_SCALE`); rows of a column stage 1 does not
        estimate (a count mismatch of a valve's increments) are zero.
    numpy.ndarray
        ``d theta1 / d db`` (n, k): how stage 1's values move with the deadbands it left
        nominal (:func:`nominal_deadbands`' order), per V (:func:`_jacobian`).
    """
    prob = Problem(st, rig, s1.weights, settings.equation_error)
    r, J, blocks, sol, rhs = _jacobian(prob, s1, settings.uncertainty.db_step)
    n1 = J.shape[1]
    per_sample = (J * r[:, None]).reshape(-1, 2, n1).sum(axis=1)
    b = int(round(settings.uncertainty.hac_s / st.dt))
    JtJ = J.T @ J
    H1inv = np.linalg.pinv(JtJ)
    n = per_sample.shape[0]
    meat = bartlett_meat(per_sample, b) * (n / max(1, n - n1))
    V1 = H1inv @ meat @ H1inv
    T = np.zeros((par.kind.size, n1))
    db_cols = [i for i, _, _ in blocks if s1.deadband_identified[i]]
    first = {i: c for i, c, _ in blocks}
    size = {i: TL.shape[1] for i, _, TL in blocks}
    seen: dict[int, int] = {}
    for c in range(par.kind.size):
        i = int(par.valve[c])
        if par.kind[c] == BETA:
            T[c, 0] = -1.0 / max(sol[0], 1e-12)  # theta = beta / beta_1 = u_1 / u
        elif par.kind[c] == AIR:
            T[c, 1] = 1.0  # both in units of AIR_SCALE
        elif par.kind[c] == DEADBAND and i in db_cols:
            T[c, N_HEAD + sum(size.values()) + db_cols.index(i)] = 1.0
        elif par.kind[c] == KNOT_INCREMENT and i in first:
            j = seen.get(i, 0)
            seen[i] = j + 1
            if int(np.sum((par.valve == i) & (par.kind == KNOT_INCREMENT))) == size[i]:
                T[c, first[i] + j] = 1.0
    return T @ V1 @ T.T, T @ bounded_response(JtJ, sol, rhs)


def frozen_covariance(st: Stacked, rig: Rig, s1: Stage1Result, par: Parametrisation,
                      free: np.ndarray, theta2: np.ndarray, settings: IdentifySettings
                      ) -> tuple[np.ndarray, float]:
    """Covariance of ``par``'s parameters and the nominal deadbands
    (:func:`nominal_deadbands`) as stage 1 leaves them, and the factor:
    :func:`stage1_covariance` of the logs ``st`` times :func:`discrepancy_scale` of stage
    1's start ``par.theta0`` against stage 2's values ``theta2`` of the parameters
    ``free`` (a mask over ``par``'s; 1 with ``scale_stage1`` off); the nominal deadbands
    with variance ``nominal_deadband_sd`` squared (V^2, not scaled, uncorrelated with
    each other), and through stage 1's response to them, ``D = d theta1 / d db``,
    covariance ``D s^2 D^T`` of its values and ``D s^2`` between them and the deadbands."""
    n, m = par.kind.size, sum(nominal_deadband_valves(s1))
    V_s, D = stage1_covariance(st, rig, s1, par, settings)
    c2 = (discrepancy_scale(par.theta0[free], theta2, np.diag(V_s)[free])
          if settings.uncertainty.scale_stage1 else 1.0)
    s2 = settings.uncertainty.nominal_deadband_sd**2
    V1 = np.zeros((n + m, n + m))
    V1[:n, :n] = c2 * V_s + s2 * (D @ D.T)
    V1[:n, n:] = s2 * D
    V1[n:, :n] = s2 * D.T
    V1[n:, n:] = s2 * np.eye(m)
    return V1, c2


def discrepancy_scale(theta1: np.ndarray, theta2: np.ndarray, var1: np.ndarray) -> float:
    """Factor ``c^2 >= 1`` on stage 1's covariance from its discrepancy with stage 2.

    Stage 1's sandwich measures the scatter its residuals imply, not its deterministic
    error on a given excitation (the equation error's filtered regressors;
    docs/identification.md, "Uncertainty"). On the parameters both stages estimate, stage 2
    (consistent where the model holds) shows that error: ``c^2 = max(1, (t / z)^2
    mean((theta2 - theta1)^2 / var1))`` over the ``n`` parameters compared, ``t / z`` the
    ratio of the 97.5 % quantiles of Student's t with ``n`` degrees of freedom and of the
    normal distribution (the scale is estimated from ``n`` squares, so that ``estimate +-
    1.96 SE`` keeps 95 %: tests/identify/uncertainty/test_twostep.py). The mean's expectation is
    ``1 + V2 / V1`` if stage 1 were unbiased and the stages independent, so the factor
    errs on the wide side; it assumes stage 1 errs alike, in units of its SE, on the
    values stage 2 keeps as on those it estimates.

    Parameters
    ----------
    theta1, theta2 : numpy.ndarray
        Stage 1's and stage 2's values of the free parameters (units of ``theta``).
    var1 : numpy.ndarray
        Stage 1's variances of them (:func:`stage1_covariance`'s diagonal); entries
        without a positive finite variance are left out.

    Returns
    -------
    float
        ``c^2`` (1 where no parameter qualifies).
    """
    ok = np.isfinite(var1) & (var1 > 0.0)
    n = int(ok.sum())
    if n == 0:
        return 1.0
    q = stats.t.ppf(0.975, n) / stats.norm.ppf(0.975)
    return max(1.0, q * q * float(np.mean((theta2[ok] - theta1[ok]) ** 2 / var1[ok])))


def nominal_deadband_valves(s1: Stage1Result) -> list[bool]:
    """Per valve: whether its deadband is one stage 1 left nominal on a valve it
    identified (its table is fitted relative to it)."""
    return [bool(s1.free.n_free(i) > 0 and not s1.deadband_identified[i])
            for i in range(len(s1.params.deadbands))]


def nominal_deadbands(s1: Stage1Result, layout: Layout) -> np.ndarray:
    """Columns (``p``'s size x m) of the deadbands stage 1 left nominal
    (:func:`nominal_deadband_valves`), in valve order."""
    cols = [layout.direction(deadbands={i: 1.0})
            for i, nominal in enumerate(nominal_deadband_valves(s1)) if nominal]
    return np.array(cols).reshape(-1, layout.size).T

"""Two-step covariance of identification: stage 1's uncertainty in stage 2's intervals.

Stage 2 (:mod:`~pvtool.identify.output_error`) keeps the parameters it hardly determines
at their stage-1 values (:func:`~pvtool.identify.shooting.determined`). Its free
parameters ``theta2`` solve ``g2(theta2; theta1) = 0`` with ``theta1`` those frozen
values, so (Murphy & Topel 1985; Newey & McFadden 1994, sec. 6)
``d theta2 / d theta1 = -H22^-1 H21`` (``H21`` the condensed Gauss-Newton coupling of the
free and frozen parameters) and the covariance of ``theta2`` gains
``(H22^-1 H21) V1 (H22^-1 H21)^T`` (:func:`two_step`), ``V1`` the stage-1 covariance of
the frozen values (:func:`stage1_covariance`; for a deadband stage 1 left at its
nominal value, :data:`NOMINAL_DEADBAND_SD`, :func:`nominal_deadbands`). The frozen
parameters keep ``V1`` (their stage-1 uncertainty) instead of zero, and the knots a
frozen increment or deadband moves (the interpolated knots below and between the
identified ones, the whole table shifted by its deadband) get theirs through
``p = p0 + M theta``. The entries a frozen value or a nominal deadband sets are marked
``from stage 1`` / ``nominal`` (:func:`prior_status`) and shown with that standard
error and interval in model.toml, summary.json, the report and ``pvtool export``.

``V1`` is stage 1's own estimate (:mod:`~pvtool.identify.equation_error`) linearised at its
solution: the Gauss-Newton matrix of the weighted equation errors in ``[beta0/beta,
alpha0/AIR_SCALE, knot increments, identified deadbands]`` (the deadband columns by a
central difference of the filtered regressors, :data:`DB_STEP`) and a Newey-West sandwich
over the per-sample scores (Bartlett kernel, the bandwidth of stage 2's sandwich: the
filtered residuals are correlated over the Savitzky-Golay window and the model error longer,
:func:`bartlett_meat`). Stage 1 reports only standard errors of white-noise theory and none
for the deadbands (found by a grid search), hence this covariance.

Not included: the cross term of the two stages' scores (both stages use the same
samples), which needs the stage-1 sample scores aligned with stage 2's shooting
intervals; its sign is not known in advance (README "Reproduction", coverage section,
measures what the correction does without it).

A deadband stage 1 does not identify (too little data just above it) stays at its
nominal value, often 0.1-0.35 V off, and the valve's knots are fitted relative to it:
with that value exact, 8-12 % of those knots' intervals covered the truth on synthetic
logs. It is treated as a frozen value of standard deviation :data:`NOMINAL_DEADBAND_SD`
(the design range, not fitted to any coverage), and the values stage 1 fitted for it
move with it: ``D = d theta1 / d db`` (:func:`_jacobian`) gives them ``D s^2 D^T`` and
``D s^2`` with the deadband (:func:`frozen_covariance`). Stage 1's own covariance is
multiplied by :func:`discrepancy_scale`: its sandwich sees the scatter of its residuals,
not its deterministic error on the excitation, which its differences from stage 2 show
(README "Reproduction", coverage section, ninth session). Valves stage 1 did not identify at all
and the knots above the highest identified one stay exact: they are not fitted, and the
samples that reach them are left out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats

from pvtool.identify.continuity import (
    N_HEAD,
    VALVE_SIGNS,
    Problem,
    Stacked,
    nnls_normal,
    stack,
    valve_basis,
)
from pvtool.identify.equation_error import Stage1Result
from pvtool.identify.knots import K_SCALE
from pvtool.identify.preprocess import Prepared
from pvtool.identify.shooting import (
    AIR,
    BETA,
    DEADBAND,
    FROM_STAGE1,
    KNOT_INCREMENT,
    NOMINAL,
    NOT_DETERMINED,
    Parametrisation,
    owners,
)
from pvtool.model.params import Rig

#: Step (V) of the central difference of the filtered regressors in a deadband.
DB_STEP = 1.0e-3
#: Standard deviation (V) of a deadband held at its nominal value: DESIGN.md's range of
#: the cartridges' deadbands, 1.5..2.5 V, as a uniform distribution (1 V / sqrt(12)).
NOMINAL_DEADBAND_SD = 1.0 / math.sqrt(12.0)


def bartlett_meat(S: np.ndarray, bandwidth: int) -> np.ndarray:
    """``sum_{|k-l| <= b} (1 - |k-l|/(b+1)) s_k s_l^T`` over the rows ``s_k`` of ``S``
    (the Newey-West middle matrix, Bartlett kernel), computed as ``1/(b+1)`` times the
    sum of outer products of all moving sums of ``b+1`` rows (zero-padded ends): one
    matrix product for any bandwidth."""
    b = max(int(bandwidth), 0)
    pad = np.zeros((b, S.shape[1]))
    c = np.cumsum(np.vstack([pad, S, pad, np.zeros((1, S.shape[1]))]), axis=0)
    c = np.vstack([np.zeros((1, S.shape[1])), c])
    m = c[b + 1:] - c[:-(b + 1)]  # moving sums of b+1 rows, every start
    return m.T @ m / (b + 1.0)


def _jacobian(prob: Problem, s1: Stage1Result
              ) -> tuple[np.ndarray, np.ndarray, list, np.ndarray, np.ndarray]:
    """Weighted residuals (2 m,) and their Jacobian (2 m, n1) of stage 1 at its solution
    in ``[u, u_air, increments (block order), identified deadbands (valve order)]``, the blocks,
    the solution, and ``(dJ/d db)^T r - J^T J_db`` (n1, k) for the deadbands stage 1 left
    nominal on the valves it fits (:func:`nominal_deadbands`' order): differentiating the
    normal equations ``J^T r = 0``, ``d theta1 / d db = H^-1`` times it (the residuals are
    not small, so their curvature term stays); rows interleaved as (equation 0, equation
    1) per sample."""
    nm = prob.assemble(s1.deadbands, s1.free)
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
        db = s1.deadbands[i]
        dB = (valve_basis(st, i, grid, db + DB_STEP, nm.rows)
              - valve_basis(st, i, grid, db - DB_STEP, nm.rows)) / (2.0 * DB_STEP)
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


def _held_solve(H: np.ndarray, rhs: np.ndarray, held: np.ndarray) -> np.ndarray:
    """``H^-1 rhs`` with the parameters ``held`` (at a bound of their fit) fixed: their
    rows are 0 and the others solve the system without them (pseudo-inverse)."""
    out = np.zeros((H.shape[0], rhs.shape[1]))
    free = ~held
    out[free] = np.linalg.pinv(H[np.ix_(free, free)]) @ rhs[free]
    return out


def bounded_response(JtJ: np.ndarray, sol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``d theta1 / d db`` (n1, k) from stage 1's normal matrix ``JtJ`` and
    :func:`_jacobian`'s ``rhs``, with the values its non-negative least squares holds at
    0 (``sol``, the first ``sol.size`` columns; the deadband columns after them are
    unbounded) held there: a deadband moved by a little leaves such a value at its bound,
    so it does not move, and the others respond with it fixed."""
    held = np.zeros(JtJ.shape[0], dtype=bool)
    held[:sol.size] = sol <= 0.0
    return _held_solve(JtJ, rhs, held)


def stage1_covariance(st: Stacked, rig: Rig, s1: Stage1Result, par: Parametrisation,
                      bandwidth_s: float) -> tuple[np.ndarray, np.ndarray]:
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
    bandwidth_s : float
        Bandwidth of the Bartlett kernel over the samples' scores, s.

    Returns
    -------
    numpy.ndarray
        Covariance (n, n) in the units of ``par``'s ``theta`` (relative beta, V, units of
        :data:`~pvtool.identify.knots.K_SCALE`); rows of a column stage 1 does not
        estimate (a count mismatch of a valve's increments) are zero.
    numpy.ndarray
        ``d theta1 / d db`` (n, k): how stage 1's values move with the deadbands it left
        nominal (:func:`nominal_deadbands`' order), per V (:func:`_jacobian`).
    """
    prob = Problem(st, rig, s1.weights)
    r, J, blocks, sol, rhs = _jacobian(prob, s1)
    n1 = J.shape[1]
    per_sample = (J * r[:, None]).reshape(-1, 2, n1).sum(axis=1)
    b = int(round(bandwidth_s / st.dt))
    JtJ = J.T @ J
    H1inv = np.linalg.pinv(JtJ)
    meat = bartlett_meat(per_sample, b) * (per_sample.shape[0] / max(1, per_sample.shape[0] - n1))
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


def frozen_covariance(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result,
                      par: Parametrisation, bandwidth_s: float, keep: np.ndarray,
                      theta2: np.ndarray) -> tuple[np.ndarray, float]:
    """Covariance of ``par``'s parameters and the :func:`nominal_deadbands` as stage 1
    leaves them, and the factor: :func:`stage1_covariance` of the logs ``preps`` times
    :func:`discrepancy_scale` of stage 1's start ``par.theta0`` against stage 2's values
    ``theta2`` of the parameters ``keep`` (the free ones; entries past those of ``par``
    are ignored); the nominal deadbands with variance :data:`NOMINAL_DEADBAND_SD` squared
    (V^2, not scaled, uncorrelated with each other), and through stage 1's response to
    them, ``D = d theta1 / d db``, covariance ``D s^2 D^T`` of its values and ``D s^2``
    between them and the deadbands."""
    n, m = par.kind.size, nominal_deadbands(s1, par.M.shape[0]).shape[1]
    V_s, D = stage1_covariance(stack(preps, rig), rig, s1, par, bandwidth_s)
    free = np.asarray(keep, dtype=bool)[:n]
    c2 = discrepancy_scale(par.theta0[free], theta2, np.diag(V_s)[free])
    s2 = NOMINAL_DEADBAND_SD**2
    V1 = np.zeros((n + m, n + m))
    V1[:n, :n] = c2 * V_s + s2 * (D @ D.T)
    V1[:n, n:] = s2 * D
    V1[n:, :n] = s2 * D.T
    V1[n:, n:] = s2 * np.eye(m)
    return V1, c2


def discrepancy_scale(theta1: np.ndarray, theta2: np.ndarray, var1: np.ndarray) -> float:
    """Factor ``c^2 >= 1`` on stage 1's covariance from its discrepancy with stage 2.

    Stage 1's sandwich measures the scatter its residuals imply, not its deterministic
    error on a given excitation (the equation error's filtered regressors: README
    "Reproduction", coverage section). On the parameters both stages estimate, stage 2
    (consistent where the model holds) shows that error: ``c^2 = max(1, (t / z)^2
    mean((theta2 - theta1)^2 / var1))`` over the ``n`` parameters compared, ``t / z`` the
    ratio of the 97.5 % quantiles of Student's t with ``n`` degrees of freedom and of the
    normal distribution (the scale is estimated from ``n`` squares, so that ``estimate +-
    1.96 SE`` keeps 95 %: tests/identify/test_twostep.py). The mean's expectation is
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


def nominal_deadbands(s1: Stage1Result, size: int) -> np.ndarray:
    """Columns (``size`` x m) of ``p`` for the deadbands stage 1 left nominal on the
    valves it identified (their tables are fitted relative to them)."""
    cols = []
    for i in range(len(s1.deadbands)):
        if s1.free.n_free(i) > 0 and not s1.deadband_identified[i]:
            cols.append(np.eye(size)[1 + i])
    return np.array(cols).reshape(-1, size).T


def two_step(cov2: np.ndarray, H: np.ndarray, keep: np.ndarray, V1: np.ndarray,
             active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The two-step covariance of all of stage 2's parameters, free and frozen.

    Parameters
    ----------
    cov2 : numpy.ndarray
        Stage 2's covariance of its free parameters with the frozen ones exact.
    H : numpy.ndarray
        Condensed Gauss-Newton matrix in all parameters (free and frozen).
    keep : numpy.ndarray of bool
        The free parameters.
    V1 : numpy.ndarray
        Stage 1's covariance of all parameters (:func:`stage1_covariance`).
    active : numpy.ndarray of bool, optional
        Of the free parameters (``keep``'s order), those at a bound of stage 2's fit
        (:func:`~pvtool.identify.shooting.at_bounds`): a frozen value moved by a little
        leaves them there, so their rows of ``A`` are 0 and the others' ``A`` is that of
        the free parameters off their bounds (as :func:`bounded_response` for stage 1).

    Returns
    -------
    numpy.ndarray
        Covariance of all parameters (free: ``cov2 + A V11 A^T``, frozen: ``V11``,
        ``A = H22^-1 H21``; between them ``-A V11``).
    numpy.ndarray
        ``d theta2 / d theta1 = -A`` (free x frozen).
    """
    fr = ~keep
    held = (np.zeros(int(keep.sum()), dtype=bool) if active is None
            else np.asarray(active, dtype=bool))
    A = _held_solve(H[np.ix_(keep, keep)], H[np.ix_(keep, fr)], held)
    V11 = V1[np.ix_(fr, fr)]
    out = np.zeros_like(H)
    out[np.ix_(keep, keep)] = cov2 + A @ V11 @ A.T
    out[np.ix_(keep, fr)] = -A @ V11
    out[np.ix_(fr, keep)] = (-A @ V11).T
    out[np.ix_(fr, fr)] = V11
    return out, -A


def prior_status(status: Sequence[str], M: np.ndarray, keep: np.ndarray, var: np.ndarray,
                 n_nominal: int) -> list[str]:
    """The statuses of ``p`` with the values stage 2 keeps from stage 1 that have a
    variance marked so.

    Parameters
    ----------
    status : sequence of str
        Per entry of ``p``: :func:`~pvtool.identify.shooting.parameter_status` of the
        final (free) parameters.
    M : numpy.ndarray
        Columns of ``p`` of all parameters, free and frozen, the last ``n_nominal`` the
        :func:`nominal_deadbands`.
    keep : numpy.ndarray of bool
        The free parameters (the columns of ``M``).
    var : numpy.ndarray
        Variance of each parameter (diagonal of :func:`two_step`'s covariance).
    n_nominal : int
        Number of nominal deadbands at the end of ``M``.

    Returns
    -------
    list of str
        ``status`` with the entry a frozen parameter sets :data:`FROM_STAGE1` and a
        nominal deadband :data:`NOMINAL` where that parameter's own variance is
        positive and finite (else, e.g. stage 1 did not estimate it or the prior is 0,
        it stays :data:`NOT_DETERMINED`).
    """
    out = list(status)
    first_nominal = M.shape[1] - n_nominal
    for c, j in enumerate(owners(M)):
        if keep[c] or out[j] != NOT_DETERMINED or not (np.isfinite(var[c]) and var[c] > 0):
            continue
        out[j] = NOMINAL if c >= first_nominal else FROM_STAGE1
    return out

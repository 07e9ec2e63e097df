"""Stage 2 of identification: output error by multiple shooting and Gauss-Newton.

The chamber pressures are simulated by :class:`~pvtool.identify.pressure_model.PressureModel`
(Eqs. (3)-(4) with the valve dynamics) over the shooting windows of
:mod:`~pvtool.identify.shooting`, each interval with its own initial pressures (starting
from the measured ones); the residuals are the simulated minus measured pressures, and
within a window the interval ends must meet the next interval's start (continuity
constraints).

Solver: Gauss-Newton with forward sensitivities (Jacobians of each step by CasADi's
automatic differentiation, chained along the interval), the constraints eliminated by
condensing (the shooting states of a window follow its first state linearly,
:func:`_condense_window`), Levenberg-Marquardt damping, a backtracking line search on the
whole step (:func:`_line_search`; merit: the residuals plus :data:`DEFECT_WEIGHT` times
the defects) and the parameter bounds of the
:class:`~pvtool.identify.shooting.Parametrisation` by a bounded linear least-squares step
(:func:`~pvtool.identify.shooting.bounded_step`). After the first iteration the parameters
the output error hardly determines keep their stage-1 values
(:func:`~pvtool.identify.shooting.determined`).

Covariance (issue 12, part 5): the residuals are far from white (their autocorrelation
is about 0.95 at 10 ms: sensor noise is white, but model error and the free-run drift
within a window are not), so ``sigma^2 (J^T J)^-1`` understates the uncertainty many
times over. The covariance is a sandwich ``N/(N-n) H^-1 meat H^-1`` (``H`` the condensed
Gauss-Newton matrix, ``n`` free parameters, :func:`_covariances`) whose meat is a
Newey-West (Bartlett kernel) sum over the profiled scores of the ``N`` shooting
intervals, with a bandwidth of :data:`HAC_S` s inside each window and none across
windows (:func:`~pvtool.identify.twostep.bartlett_meat` per window): each window is its
own free run from estimated initial pressures (the validation autocorrelation has
decayed by 0.25 s). An interval's score is its part of the window's score of theta with
the window's initial states profiled out (``g_k - H_tw H_ww^-1 g_wk``). It replaced a
cluster sandwich of 2 s blocks of windows, of rank at most G - 1 for G blocks (README
"Reproduction"). The knots' variance gains the grid term (:mod:`~pvtool.identify.gridterm`).

Two-step correction (:mod:`~pvtool.identify.twostep`): the final Gauss-Newton matrix is
built in the free and the frozen parameters, so that ``-H22^-1 H21`` carries stage 1's
covariance of the frozen values into the free ones, and the frozen ones report it
(``cov_p_stage2``: with them exact), as do deadbands stage 1 left nominal (the design
range); their status says so (:func:`~pvtool.identify.twostep.prior_status`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.errors import InputError
from pvtool.identify import gridterm, twostep
from pvtool.identify.equation_error import Stage1Result
from pvtool.identify.fit import nrmse_fit
from pvtool.identify.preprocess import Prepared
from pvtool.identify.pressure_model import INTERVAL_S, PressureModel
from pvtool.identify.shooting import (
    Parametrisation,
    Window,
    at_bounds,
    bounded_step,
    determined,
    freeze,
    parameter_status,
    parametrise,
    shooting_windows,
)
from pvtool.model.params import Rig

#: Scale of the residuals inside the solver, 1/Pa.
RES_SCALE = 1.0e-4
#: Weight of the (scaled) continuity defects in the merit function of the line search.
DEFECT_WEIGHT = 100.0
#: Gauss-Newton iterations at most, and relative merit decrease that stops them.
MAX_ITER = 8
TOL = 1.0e-3
#: Shooting intervals whose sensitivities are computed together (bounds the memory of a
#: Gauss-Newton iteration independently of the log length).
BATCH_INTERVALS = 600
#: Bandwidth (s) of the Bartlett kernel over the shooting intervals' scores inside a
#: window in the robust covariance (see the module docstring).
HAC_S = 0.5


@dataclass(frozen=True)
class Stage2Result:
    """Result of the output-error stage: p (:class:`~pvtool.identify.pressure_model.Layout`)
    and its covariance (Pa, V, m^3/s/sqrt(Pa) squared), the free parameters theta of the
    :class:`~pvtool.identify.shooting.Parametrisation` and theirs, the residual RMS of P1,
    P2 (Pa) and fit % on the identification data, iterations, samples, each entry's
    status (``parameter_status``; :func:`~pvtool.identify.twostep.prior_status`), for
    comparison the covariances of p with white residuals (``sigma^2 H^-1``) and with exact
    frozen values (neither with the grid term), the factor on stage 1's covariance
    (:func:`~pvtool.identify.twostep.discrepancy_scale`) and the grid term's variance per
    entry of p (:func:`~pvtool.identify.gridterm.grid_variance`, included in cov_p)."""

    p: np.ndarray
    cov_p: np.ndarray
    theta: np.ndarray
    cov_theta: np.ndarray
    rms: tuple[float, float]
    fit: tuple[float, float]
    iterations: int
    n_samples: int
    converged: bool
    status_p: tuple[str, ...] = ()
    cov_p_white: np.ndarray | None = None
    cov_p_stage2: np.ndarray | None = None
    stage1_scale: float = 1.0
    grid_var: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class _Shooting:
    """The model, the windows and their inputs side by side (N_IN, sum K L)."""

    model: PressureModel
    wins: list[Window]
    U: np.ndarray

    def batches(self) -> list[tuple[int, int, int, int]]:
        """Consecutive groups of windows of about :data:`BATCH_INTERVALS` intervals:
        (first window, end window, first interval, end interval)."""
        out, w0, c0, c = [], 0, 0, 0
        for j, w in enumerate(self.wins):
            c += w.K
            if c - c0 >= BATCH_INTERVALS or j == len(self.wins) - 1:
                out.append((w0, j + 1, c0, c))
                w0, c0 = j + 1, c
        return out

    @property
    def n_res(self) -> int:
        """Number of residuals (both pressures)."""
        return 2 * sum(w.K * self.model.L for w in self.wins)

    def trajectories(self, S: list[np.ndarray], p: np.ndarray) -> list[np.ndarray]:
        """Per window, the simulated pressures (2, K, L) after each step of each interval
        from the shooting states ``S``."""
        L = self.model.L
        Psim = self.model.intervals(np.hstack(S), self.U, p)
        out = []
        col = 0
        for w in self.wins:
            out.append(Psim[:, col * L:(col + w.K) * L].reshape(2, w.K, L))
            col += w.K
        return out


@dataclass(frozen=True, eq=False)
class _Iterate:
    """A Gauss-Newton iterate: free parameters, parameter vector, shooting states (one
    (2, K) array per window, Pa), scaled residual and defect sums of squares, merit."""

    theta: np.ndarray
    p: np.ndarray
    S: list[np.ndarray]
    rss: float
    dss: float

    @property
    def merit(self) -> float:
        return self.rss + DEFECT_WEIGHT * self.dss


def _evaluate(sh: _Shooting, theta: np.ndarray, p: np.ndarray, S: list[np.ndarray]
              ) -> _Iterate:
    """The iterate at ``theta`` (``p``) and ``S`` with its merit parts."""
    L = sh.model.L
    rss = dss = 0.0
    for w, s, ps in zip(sh.wins, S, sh.trajectories(S, p), strict=True):
        # residuals: state at the interval start, then the simulated samples 1..L-1
        sim = np.concatenate([s[:, :, None], ps[:, :, :-1]], axis=2).reshape(2, -1)
        r = (sim - w.Y[:, :w.K * L]) * RES_SCALE
        rss += float((r * r).sum())
        if w.K > 1:
            d = (ps[:, :-1, -1] - s[:, 1:]) * RES_SCALE
            dss += float((d * d).sum())
    return _Iterate(theta=theta, p=p, S=S, rss=rss, dss=dss)


@dataclass(frozen=True, eq=False)
class _Condensed:
    """One window condensed onto its first shooting state: the inverse of its Hessian
    block, its coupling to theta, its gradient and, per interval, the affine map
    ``(a, B, D)`` from (first state step, theta step) to that interval's state step."""

    Hinv: np.ndarray
    Hwt: np.ndarray
    gw: np.ndarray
    recs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    scores: np.ndarray

    @property
    def score(self) -> np.ndarray:
        """The window's profiled score of theta (the sum of its intervals')."""
        return self.scores.sum(axis=0)

    def restricted(self, keep: np.ndarray) -> _Condensed:
        """The same with only the parameters ``keep``."""
        return _Condensed(self.Hinv, self.Hwt[:, keep], self.gw,
                          [(a, B, D[:, keep]) for a, B, D in self.recs],
                          self.scores[:, keep])

    def state_step(self, dth: np.ndarray) -> np.ndarray:
        """Step (2, K) of the window's shooting states for the parameter step ``dth``."""
        ds1 = -self.Hinv @ (self.gw + self.Hwt @ dth)
        return np.column_stack([a + B @ ds1 + D @ dth for a, B, D in self.recs])


def _condense_window(w: Window, s: np.ndarray, sens: tuple[np.ndarray, ...],
                     Hq: np.ndarray, gq: np.ndarray) -> _Condensed:
    """Condense window ``w`` with shooting states ``s``; ``sens``: its simulated
    pressures, d P / d P0 and d P / d theta per step. Adds the window's part of the
    reduced Gauss-Newton matrix and gradient to ``Hq`` and ``gq`` (in place); the
    window's part of the gradient is its ``score``, the profiled score of theta, the sum
    of its intervals' ``scores`` (what :func:`_covariances` uses)."""
    Pk, Sx, St = sens
    K = w.K
    L = Pk.shape[0] // K
    n_th = Hq.shape[0]
    a = np.zeros(2)
    B = np.eye(2)
    D = np.zeros((2, n_th))
    Hww = np.zeros((2, 2))
    Hwt = np.zeros((2, n_th))
    gt = np.zeros((K, n_th))  # each interval's gradient in theta before condensing
    gwk = np.zeros((K, 2))  # and in the window's first state
    recs = []
    for k in range(K):
        sl = slice(k * L, (k + 1) * L)
        sx, st_, pk = Sx[sl], St[sl], Pk[sl]
        # rows: j = 0 (the state itself), j = 1..L-1 (simulated)
        SxJ = np.concatenate([np.eye(2)[None], sx[:-1]], axis=0)
        StJ = np.concatenate([np.zeros((1, 2, n_th)), st_[:-1]], axis=0)
        sim = np.concatenate([s[:, k][None], pk[:-1]], axis=0)
        y = w.Y[:, k * L:(k + 1) * L].T
        e = (sim - y) * RES_SCALE + np.einsum("jab,b->ja", SxJ, a) * RES_SCALE
        Jw = np.einsum("jab,bc->jac", SxJ, B) * RES_SCALE
        Jt = (np.einsum("jab,bc->jac", SxJ, D) + StJ) * RES_SCALE
        Jw2, Jt2, e2 = Jw.reshape(-1, 2), Jt.reshape(-1, n_th), e.reshape(-1)
        Hww += Jw2.T @ Jw2
        Hwt += Jw2.T @ Jt2
        gwk[k] = Jw2.T @ e2
        Hq += Jt2.T @ Jt2
        gt[k] = Jt2.T @ e2
        recs.append((a.copy(), B.copy(), D.copy()))
        if k < K - 1:
            c_def = pk[-1] - s[:, k + 1]
            a = c_def + sx[-1] @ a
            B = sx[-1] @ B
            D = sx[-1] @ D + st_[-1]
    Hinv = np.linalg.inv(Hww + 1e-12 * np.eye(2))
    Hq -= Hwt.T @ Hinv @ Hwt
    gw = gwk.sum(axis=0)
    scores = gt - gwk @ Hinv @ Hwt  # (K, n_th): sums to gt - Hwt^T Hinv gw
    gq += scores.sum(axis=0)
    return _Condensed(Hinv, Hwt, gw, recs, scores)


def _gauss_newton(sh: _Shooting, cur: _Iterate, M: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, list[_Condensed]]:
    """Reduced Gauss-Newton matrix and gradient in theta (``p = p0 + M theta``) at
    ``cur``, and the condensed windows."""
    L = sh.model.L
    n_th = M.shape[1]
    Hq = np.zeros((n_th, n_th))
    gq = np.zeros(n_th)
    cond = []
    for w0, w1, c0, c1 in sh.batches():
        # The sensitivities of one batch of windows at a time: memory stays bounded by
        # the batch, not the log (2 (3 + n_p) floats per sample).
        Pk, Sx, Sp = sh.model.sensitivities(np.hstack(cur.S[w0:w1]),
                                            sh.U[:, c0 * L:c1 * L], cur.p)
        St = Sp @ M  # (batch intervals L, 2, n_th)
        col = 0
        for w, s in zip(sh.wins[w0:w1], cur.S[w0:w1], strict=True):
            sl = slice(col * L, (col + w.K) * L)
            cond.append(_condense_window(w, s, (Pk[sl], Sx[sl], St[sl]), Hq, gq))
            col += w.K
        del Pk, Sx, Sp, St
    return Hq, gq, cond


def _line_search(sh: _Shooting, par: Parametrisation, cur: _Iterate, H: np.ndarray,
                 g: np.ndarray, cond: list[_Condensed], lam: float
                 ) -> tuple[_Iterate | None, float]:
    """A damped bounded step, backtracked on the whole step (parameters, shooting states,
    defects); the damping ``lam`` grows tenfold while no step lowers the merit (six
    tries). Returns the new iterate (None if none is better) and the damping."""
    for _ in range(6):
        dth = bounded_step(H, g, lam, cur.theta, par.lb, par.ub)
        dS = [c.state_step(dth) for c in cond]
        for alpha in (1.0, 0.5, 0.25):
            th_new = cur.theta + alpha * dth
            p_new = par.p0 + par.M @ th_new
            S_new = [s + alpha * d for s, d in zip(cur.S, dS, strict=True)]
            new = _evaluate(sh, th_new, p_new, S_new)
            if new.merit < cur.merit:
                return new, lam
        lam *= 10.0
    return None, lam


def _covariances(sh: _Shooting, cond: list[_Condensed], H: np.ndarray, M: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Covariance of theta, then of p: the robust sandwich of the module docstring,
    ``N/(N-n) H^-1 meat H^-1``, the meat the sum over the windows of
    :func:`~pvtool.identify.twostep.bartlett_meat` of their intervals' profiled scores at
    the optimum with a bandwidth of :data:`HAC_S` s (``N`` intervals, ``n`` free
    parameters)."""
    n_int = sum(c.scores.shape[0] for c in cond)
    bandwidth = int(round(HAC_S / INTERVAL_S))
    meat = sum(twostep.bartlett_meat(c.scores, bandwidth) for c in cond) \
        * (n_int / max(1, n_int - H.shape[0]))
    Hinv = np.linalg.pinv(H)
    cov_th = Hinv @ meat @ Hinv
    return cov_th, M @ cov_th @ M.T


def _white_covariance(sh: _Shooting, cur: _Iterate, H: np.ndarray, M: np.ndarray
                      ) -> np.ndarray:
    """Covariance of p if the residuals were white, ``sigma^2 H^-1`` (for comparison)."""
    dof = max(1, sh.n_res - cur.theta.size - 2 * len(sh.wins))
    return M @ (cur.rss / dof * np.linalg.pinv(H)) @ M.T


def _fit(sh: _Shooting, cur: _Iterate) -> tuple[tuple[float, ...], tuple[float, ...], int]:
    """RMS (Pa) and fit (%) of P1, P2 on the identification data (the multiple-shooting
    trajectories), and the number of samples."""
    L = sh.model.L
    sims, meas = [], []
    for w, s, ps in zip(sh.wins, cur.S, sh.trajectories(cur.S, cur.p), strict=True):
        sims.append(np.concatenate([s[:, :, None], ps[:, :, :-1]], axis=2).reshape(2, -1))
        meas.append(w.Y[:, :w.K * L])
    sim, mea = np.hstack(sims), np.hstack(meas)
    rms = tuple(float(np.sqrt(np.mean((sim[i] - mea[i]) ** 2))) for i in range(2))
    fit = tuple(nrmse_fit(mea[i], sim[i]) for i in range(2))
    return rms, fit, int(mea.shape[1])


def _final_covariances(sh: _Shooting, cur: _Iterate, full: Parametrisation,
                       par: Parametrisation, keep: np.ndarray, preps: Sequence[Prepared],
                       rig: Rig, s1: Stage1Result) -> tuple:
    """At the optimum ``cur``: Gauss-Newton matrix of the free parameters (``keep`` of
    ``full``, before freezing; ``par`` after), their two-step covariance, that of p, that
    of p with the frozen values exact (module docstring), the status of each entry of p."""
    M = np.hstack([full.M, nom := twostep.nominal_deadbands(s1, full.M.shape[0])])
    keep = np.concatenate([keep, np.zeros(nom.shape[1], dtype=bool)])
    H_all, _, cond = _gauss_newton(sh, cur, M)
    H = H_all[np.ix_(keep, keep)]
    cov_th, cov_p2 = _covariances(sh, [c.restricted(keep) for c in cond], H, M[:, keep])
    status = parameter_status(par, cur.theta, H)
    if keep.all():
        return H, cov_th, cov_p2, cov_p2, status, 1.0
    V1, c2 = twostep.frozen_covariance(preps, rig, s1, full, HAC_S, keep, cur.theta)
    cov_all, _ = twostep.two_step(cov_th, H_all, keep, V1, at_bounds(par, cur.theta))
    return (H, cov_all[np.ix_(keep, keep)], M @ cov_all @ M.T, cov_p2,
            twostep.prior_status(status, M, keep, np.diag(cov_all), nom.shape[1]), c2)


def output_error(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result,
                 model: PressureModel | None = None
                 ) -> tuple[Stage2Result, Parametrisation]:
    """Refine stage 1 by multiple-shooting output error (see module docstring).

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs.
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        The equation-error result (start and free set).
    model : PressureModel, optional
        The pressure model (built for the median sample time if not given).

    Returns
    -------
    Stage2Result
        The parameter vector (Pa, V, m^3/s/sqrt(Pa)), covariances, fit figures.
    Parametrisation
        The final parametrisation (without the frozen parameters).

    Raises
    ------
    InputError
        No usable stretch of at least one shooting interval.
    """
    dt = float(np.median([p.dt for p in preps]))
    model = model or PressureModel(rig, dt)
    par = parametrise(rig, model.layout, s1)
    wins = shooting_windows(preps, model.L, rig, s1)
    if not wins:
        raise InputError("identify: no usable stretch of at least "
                         f"{INTERVAL_S:g} s (without cavitation) in "
                         + ", ".join(p.path.name for p in preps))
    sh = _Shooting(model=model, wins=wins, U=np.hstack([w.U for w in wins]))
    theta = par.theta0.copy()
    # Shooting states: the measured pressures at the interval starts.
    S = [w.Y[:, :w.K * model.L:model.L].copy() for w in wins]
    cur = _evaluate(sh, theta, par.p0 + par.M @ theta, S)
    lam = 1e-3
    it = 0
    converged = False
    full = par
    keep = np.ones(theta.size, dtype=bool)
    for it in range(1, MAX_ITER + 1):
        H, g, cond = _gauss_newton(sh, cur, par.M)
        if it == 1:
            # Parameters the output error hardly determines keep their stage-1 values.
            keep = determined(H, cur.rss, sh.n_res, cur.theta, par, model.L)
            if not keep.all():
                par, theta = freeze(par, cur.theta, keep)
                cur = _Iterate(theta=theta, p=cur.p, S=cur.S, rss=cur.rss, dss=cur.dss)
                H, g = H[np.ix_(keep, keep)], g[keep]
                cond = [c.restricted(keep) for c in cond]
        new, lam = _line_search(sh, par, cur, H, g, cond, lam)
        if new is None:
            converged = True
            break
        rel = (cur.merit - new.merit) / cur.merit
        cur = new
        lam = max(lam / 3.0, 1e-7)
        if rel < TOL:
            converged = True
            break
    H, cov_th, cov_p, cov_p2, status, c2 = _final_covariances(sh, cur, full, par, keep, preps,
                                                          rig, s1)
    (rms, fit, n_samples), gvar = _fit(sh, cur), gridterm.grid_variance(cur.p, model.layout, status)
    return Stage2Result(p=cur.p, cov_p=cov_p + np.diag(gvar), theta=cur.theta, cov_theta=cov_th,
                        rms=rms, fit=fit, iterations=it, n_samples=n_samples,
                        converged=converged, status_p=tuple(status),
                        cov_p_white=_white_covariance(sh, cur, H, par.M),
                        cov_p_stage2=cov_p2, stage1_scale=c2, grid_var=gvar), par

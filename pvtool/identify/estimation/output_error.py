"""Stage 2 of identification: output error by multiple shooting and Gauss-Newton.

The chamber pressures are simulated by
:class:`~pvtool.identify.estimation.pressure_model.PressureModel` (Eqs. (3)-(4) with the
valve dynamics) over the shooting windows of :mod:`~pvtool.identify.estimation.shooting`,
each interval with its own initial pressures (starting from the measured ones); the
residuals are the simulated minus measured pressures, and within a window the interval
ends must meet the next interval's start (continuity constraints).

Solver: Gauss-Newton with forward sensitivities (Jacobians of each step by CasADi's
automatic differentiation, chained along the interval), the constraints eliminated by
condensing (the shooting states of a window follow its first state linearly,
:func:`_condense_window`), Levenberg-Marquardt damping, a backtracking line search on the
whole step (:func:`_line_search`; merit: the residuals plus ``defect_weight`` times the
defects) and the parameter bounds of the
:class:`~pvtool.identify.estimation.shooting.Parametrisation` by a bounded linear
least-squares step (:func:`~pvtool.identify.estimation.shooting.bounded_step`). After the
first iteration the parameters the output error hardly determines keep their stage-1
values (:func:`~pvtool.identify.estimation.shooting.determined`, or another
:data:`FreezeRule`). Settings: :class:`~pvtool.identify.settings.OutputErrorSettings`.

:func:`output_error` returns the optimum (:class:`Stage2Optimum`); its uncertainty is
computed from it afterwards (:mod:`pvtool.identify.uncertainty`), from the condensed
Gauss-Newton matrix and the shooting intervals' profiled scores at the optimum
(:meth:`Stage2Optimum.information`), in the directions of the free and the frozen
parameters alike.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pvtool.errors import InputError
from pvtool.identify.estimation.equation_error import Stage1Result
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.estimation.pressure_model import Layout, PressureModel
from pvtool.identify.estimation.shooting import (
    Parametrisation,
    Window,
    bounded_step,
    determined,
    freeze,
    parametrise,
    shooting_windows,
)
from pvtool.identify.evaluation.nrmse import nrmse_fit
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.settings import OutputErrorSettings
from pvtool.model.params import Rig

#: Scale of the residuals inside the solver, 1/Pa.
RES_SCALE = 1.0e-4
#: Shooting intervals whose sensitivities are computed together (bounds the memory of a
#: Gauss-Newton iteration independently of the log length).
BATCH_INTERVALS = 600

#: The rule for the parameters stage 2 keeps at their values after its first iteration:
#: called with the Gauss-Newton matrix there, the scaled residual sum of squares, the
#: number of residuals, the free parameters, their parametrisation and the samples per
#: shooting interval; returns the mask of those that stay free and the values of all
#: (the others are held at theirs).
FreezeRule = Callable[[np.ndarray, float, int, np.ndarray, Parametrisation, int],
                      tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class _Shooting:
    """The model, the windows, their inputs side by side (N_IN, sum K L) and the weight
    of the continuity defects in the merit."""

    model: PressureModel
    wins: list[Window]
    U: np.ndarray
    defect_weight: float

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
    (2, K) array per window, Pa), scaled residual sum of squares and merit (with the
    defects)."""

    theta: np.ndarray
    p: np.ndarray
    S: list[np.ndarray]
    rss: float
    merit: float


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
    return _Iterate(theta=theta, p=p, S=S, rss=rss, merit=rss + sh.defect_weight * dss)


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
    window's part of the gradient is the sum of its intervals' profiled ``scores`` (what
    the uncertainty's sandwich uses, :class:`Information`)."""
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


@dataclass(frozen=True, eq=False)
class Information:
    """Stage 2's curvature at its optimum in given parameter directions ``M`` (columns in
    ``p``): the condensed Gauss-Newton matrix ``H`` of the scaled residuals, and per
    shooting window its intervals' profiled scores (intervals, columns), ``g_k - H_tw
    H_ww^-1 g_wk``: an interval's part of the window's score with the window's initial
    states profiled out."""

    H: np.ndarray
    scores: list[np.ndarray]

    def restricted(self, keep: np.ndarray) -> Information:
        """The same for the columns ``keep`` only."""
        return Information(self.H[np.ix_(keep, keep)], [s[:, keep] for s in self.scores])


@dataclass(frozen=True, eq=False)
class Stage2Optimum:
    """Stage 2's optimum.

    ``params``: the values by name (Pa, -, V, m^3/s/sqrt(Pa)); ``p``: the same as the
    pressure model's vector; ``theta``: the free parameters of the final
    parametrisation ``par`` (without the frozen ones), ``full`` the parametrisation before
    freezing and ``keep`` the mask of its parameters that stayed free; the residual RMS
    (Pa) and NRMSE fit (%) of P1, P2 on the identification data (the multiple-shooting
    trajectories), the iterations, the samples fitted and whether the iterations
    converged. For the uncertainty: :meth:`information`, the scaled residual sum of
    squares ``rss``, the number of residuals ``n_res`` and of shooting windows
    ``n_windows``, and the pressure model's ``layout`` of ``p``.
    """

    params: ParameterSet[float]
    p: np.ndarray
    theta: np.ndarray
    par: Parametrisation
    full: Parametrisation
    keep: np.ndarray
    rms: tuple[float, float]
    fit: tuple[float, float]
    iterations: int
    n_samples: int
    converged: bool
    rss: float
    n_res: int
    n_windows: int
    layout: Layout
    _shooting: _Shooting | None = field(repr=False)
    _iterate: _Iterate = field(repr=False)

    def information(self, M: np.ndarray) -> Information:
        """The :class:`Information` at the optimum in the directions ``M``."""
        if self._shooting is None:
            raise ValueError("the optimum no longer holds its shooting windows (lean())")
        H, _, cond = _gauss_newton(self._shooting, self._iterate, M)
        return Information(H, [c.scores for c in cond])

    def lean(self) -> Stage2Optimum:
        """The same optimum without its shooting windows (the logs' inputs and
        pressures), once its information is no longer needed."""
        return dataclasses.replace(self, _shooting=None)


def _keep_determined(settings: OutputErrorSettings) -> FreezeRule:
    """The default :data:`FreezeRule`: the parameters the output error determines stay
    free (:func:`~pvtool.identify.estimation.shooting.determined`), at their values."""
    def rule(H: np.ndarray, rss: float, n_res: int, theta: np.ndarray,
             par: Parametrisation, L: int) -> tuple[np.ndarray, np.ndarray]:
        return determined(H, rss, n_res, theta, par, L, settings), theta
    return rule


def _shooting(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result, model: PressureModel,
              settings: OutputErrorSettings) -> _Shooting:
    """The shooting windows of ``preps`` for ``model``; InputError without one."""
    wins = shooting_windows(preps, model.L, rig, s1, settings.window_max_s)
    if not wins:
        raise InputError("identify: no usable stretch of at least "
                         f"{settings.interval_s:g} s (without cavitation) in "
                         + ", ".join(p.path.name for p in preps))
    return _Shooting(model=model, wins=wins, U=np.hstack([w.U for w in wins]),
                     defect_weight=settings.defect_weight)


def output_error(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result, model: PressureModel,
                 settings: OutputErrorSettings, freeze_rule: FreezeRule | None = None
                 ) -> Stage2Optimum:
    """Refine stage 1 by multiple-shooting output error (see module docstring).

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs.
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        The equation-error result (start and free set).
    model : PressureModel
        The pressure model (of the logs' sample time).
    settings : OutputErrorSettings
        Stage 2's settings.
    freeze_rule : FreezeRule, optional
        Which parameters keep their values after the first iteration (default: those
        the output error hardly determines).

    Returns
    -------
    Stage2Optimum
        The optimum (Pa, V, m^3/s/sqrt(Pa)) and its fit figures.

    Raises
    ------
    InputError
        No usable stretch of at least one shooting interval.
    """
    rule = freeze_rule or _keep_determined(settings)
    par = full = parametrise(rig, model.layout, s1, settings)
    sh = _shooting(preps, rig, s1, model, settings)
    theta = par.theta0.copy()
    # Shooting states: the measured pressures at the interval starts.
    S = [w.Y[:, :w.K * model.L:model.L].copy() for w in sh.wins]
    cur = _evaluate(sh, theta, par.p0 + par.M @ theta, S)
    lam, it, converged = 1e-3, 0, False
    keep = np.ones(theta.size, dtype=bool)
    for it in range(1, settings.max_iter + 1):
        H, g, cond = _gauss_newton(sh, cur, par.M)
        if it == 1:
            keep, held = rule(H, cur.rss, sh.n_res, cur.theta, par, model.L)
            if not keep.all():
                par, theta = freeze(par, held, keep)
                cur = dataclasses.replace(cur, theta=theta)
                H, g = H[np.ix_(keep, keep)], g[keep]
                cond = [c.restricted(keep) for c in cond]
        new, lam = _line_search(sh, par, cur, H, g, cond, lam)
        if new is None:
            converged = True
            break
        rel = (cur.merit - new.merit) / cur.merit
        cur = new
        lam = max(lam / 3.0, 1e-7)
        if rel < settings.tol:
            converged = True
            break
    rms, fit, n_samples = _fit(sh, cur)
    return Stage2Optimum(params=model.layout.named(cur.p), p=cur.p, theta=cur.theta, par=par,
                         full=full, keep=keep, rms=rms, fit=fit, iterations=it,
                         n_samples=n_samples, converged=converged, rss=cur.rss,
                         n_res=sh.n_res, n_windows=len(sh.wins), layout=model.layout,
                         _shooting=sh, _iterate=cur)

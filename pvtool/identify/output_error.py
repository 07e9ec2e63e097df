"""Stage 2 of identification: output error by multiple shooting and Gauss-Newton.

The chamber pressures are simulated from the measured motion and commands (DESIGN.md §1,
Eqs. (3)-(4)) with the valve dynamics included:

* inputs per sample interval ``[t_k, t_k+1]``: the valve state ``[x, xd]`` at ``t_k``
  and the held command (the openings inside the interval are the exact zero-order-hold
  response), ``x_L``, ``xLd``, ``Ps``, ``Pt`` interpolated linearly;
* integration: the two-stage L-stable Rosenbrock method ROS2 (order 2) with
  :data:`SUBSTEP` s substeps, stable for the stiff orifice dynamics at any step;
* parameters ``p = [beta, deadbands (5), knots 1..n-1 of each valve]``, all inputs of the
  compiled functions (CasADi SX, compiled with the C compiler and cached on disk).

Estimation: the usable stretches of the identification logs (between cavitation
episodes) are cut into windows of at most :data:`WINDOW_MAX_S` s and these into shooting
intervals of :data:`INTERVAL_S` s, each with its own initial pressures (starting from the
measured ones); the residuals are the simulated minus measured pressures, and within a
window the interval ends must meet the next interval's start (continuity constraints).
Each window is thus a free-run simulation over up to :data:`WINDOW_MAX_S` s from
estimated initial pressures; the windows limit how far an error of the tables near the
deadbands (where a real valve's curve is not piecewise linear) can drift a closed
chamber's pressure.

Solver: Gauss-Newton with forward sensitivities (Jacobians of each step by CasADi's
automatic differentiation, chained along the interval), the constraints eliminated by
condensing (the shooting states of a window follow its first state linearly),
Levenberg-Marquardt damping, a backtracking line search on the whole step (merit: the
residuals plus :data:`DEFECT_WEIGHT` times the defects) and the parameter bounds
(monotone non-negative tables through non-negative increments; deadbands within
:data:`DB_BOUND` V of stage 1) by a bounded linear least-squares step.

Parameters that the output error hardly determines (a knot increment whose standard
error at the start, scaled by the square root of the interval length for the correlated
residuals, exceeds :data:`FREEZE_REL` of its value; a deadband beyond :data:`FREEZE_DB`
V) keep their stage-1 values: e.g. the upper knots of a valve that is wide open only
when both chambers are connected, where the pressures barely depend on its gain.

Standard errors: ``sigma^2 (J^T J)^-1`` of the condensed problem at the optimum, with
``sigma^2`` the residual variance (zero for the frozen parameters).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.linalg import cho_factor, cho_solve, expm
from scipy.optimize import lsq_linear

from pvtool.errors import InputError
from pvtool.identify.equation_error import (
    K_SCALE,
    FreeSet,
    Stage1Result,
    beyond_identified,
    fill_table,
    increment_map,
    knot_map,
)
from pvtool.identify.preprocess import Prepared
from pvtool.model.chambers import chamber_flows, chamber_volumes, pressure_rates
from pvtool.model.params import Rig
from pvtool.model.valves import programmable_valve_flows, valve_state_matrix
from pvtool.sim.compile import compile_function

#: Largest integration substep, s.
SUBSTEP = 2.5e-4
#: Length of a shooting interval, s.
INTERVAL_S = 0.1
#: Longest window of chained intervals, s: longer stretches are split into windows, each
#: with its own (estimated) initial pressures.
WINDOW_MAX_S = 2.0
#: Shooting intervals per compiled call.
CHUNK = 40
#: Samples per call of the free-run simulator.
RUN_CHUNK = 1000
#: Upper bound of a knot increment: this many times the largest nominal gain.
K_MAX_FACTOR = 5.0
#: Stage-2 deadband bound around the stage-1 value, V.
DB_BOUND = 0.3
#: Scale of the residuals inside the solver, 1/Pa.
RES_SCALE = 1.0e-4
#: Weight of the (scaled) continuity defects in the merit function of the line search.
DEFECT_WEIGHT = 100.0
#: A knot increment (deadband) stays at its stage-1 value when its output-error standard
#: error, scaled by sqrt(interval samples) for the correlated residuals, exceeds this
#: fraction of its value (this many volts): the output error hardly informs it.
FREEZE_REL = 0.3
FREEZE_DB = 0.05
#: Gauss-Newton iterations at most, and relative merit decrease that stops them.
MAX_ITER = 8
TOL = 1.0e-3
#: Inputs per sample (see :func:`model_inputs`).
N_IN = 23


@dataclass(frozen=True)
class Layout:
    """Positions in the parameter vector p = [beta, db1..db5, K_1[1:], ..., K_5[1:]]."""

    grids: tuple[tuple[float, ...], ...]

    @property
    def n_knots(self) -> tuple[int, ...]:
        """Knots per valve, without K[0]."""
        return tuple(len(g) - 1 for g in self.grids)

    @property
    def size(self) -> int:
        """Length of p."""
        return 6 + sum(self.n_knots)

    def knot_slice(self, i: int) -> slice:
        """Slice of valve i's knots in p."""
        a = 6 + sum(self.n_knots[:i])
        return slice(a, a + self.n_knots[i])

    def pack(self, beta: float, dbs: Sequence[float], K: Sequence[Sequence[float]]
             ) -> np.ndarray:
        """p from beta (Pa), deadbands (V) and full tables (K[0] included)."""
        p = np.zeros(self.size)
        p[0] = beta
        p[1:6] = dbs
        for i in range(5):
            p[self.knot_slice(i)] = np.asarray(K[i], dtype=float)[1:]
        return p

    def unpack(self, p: np.ndarray) -> tuple[float, list[float], list[np.ndarray]]:
        """beta, deadbands and full tables from p."""
        K = [np.concatenate([[0.0], p[self.knot_slice(i)]]) for i in range(5)]
        return float(p[0]), [float(d) for d in p[1:6]], K


def _symbolic_rig(rig: Rig, layout: Layout, p: ca.SX) -> Rig:
    valves = []
    for i, v in enumerate(rig.valves):
        sl = layout.knot_slice(i)
        K = (0.0, *[p[j] for j in range(sl.start, sl.stop)])
        valves.append(dataclasses.replace(v, K=K, deadband=p[1 + i]))
    return dataclasses.replace(rig, fluid=dataclasses.replace(rig.fluid, beta=p[0]),
                               valves=tuple(valves))


def n_substeps(dt: float) -> int:
    """Integration substeps per sample interval of ``dt`` s."""
    return max(1, math.ceil(dt / SUBSTEP - 1e-9))


def valve_coefficients(rig: Rig, dt: float, n_sub: int) -> np.ndarray:
    """Opening at fraction m/n_sub of a sample interval as c0 x + c1 xd + c2 v, for
    m = 0..n_sub: shape (n_sub + 1, 3)."""
    A = valve_state_matrix(rig.valve_dynamics)
    return np.array([expm(A * dt * m / n_sub)[0] for m in range(n_sub + 1)])


def model_inputs(prep: Prepared) -> np.ndarray:
    """Inputs of the sample steps k -> k+1 for k = 0..n-2, shape (N_IN, n - 1):
    x (5), xd (5), v (5) at k; x_L, xLd, Ps, Pt at k and k+1 (each pair adjacent)."""
    a, b = slice(0, -1), slice(1, None)
    rows = [prep.x[:, a], prep.xd[:, a], prep.v[:, a]]
    for s in (prep.x_L, prep.xLd, prep.Ps, prep.Pt):
        rows += [s[None, a], s[None, b]]
    return np.vstack(rows)


class PressureModel:
    """Compiled simulators of the chamber pressures for one rig structure and sample time.

    Functions (``p``: parameter vector of :class:`Layout`, ``c``: valve coefficients):

    * ``run(P0, U, p)``: free run from ``P0`` over the inputs ``U`` (N_IN x m);
    * ``intervals(P0s, U, p)``: every shooting interval of a chunk from its own state;
    * ``sensitivities(P0s, U, p)``: the same plus d P / d P0 and d P / d p.
    """

    def __init__(self, rig: Rig, dt: float) -> None:
        self.rig = rig
        self.dt = dt
        self.layout = Layout(tuple(tuple(v.opening_grid) for v in rig.valves))
        self.n_sub = n_substeps(dt)
        self.L = max(2, int(round(INTERVAL_S / dt)))
        self.coef = valve_coefficients(rig, dt, self.n_sub).ravel()
        self._fns: dict[str, Any] = {}
        self._build()

    # --------------------------------------------------------------- equations
    def _rhs(self, P: ca.SX, tau: int, u: ca.SX, r: Rig, c: ca.SX) -> ca.SX:
        cm = [c[3 * tau + j] for j in range(3)]
        xs = [cm[0] * u[i] + cm[1] * u[5 + i] + cm[2] * u[10 + i] for i in range(5)]
        f = tau / self.n_sub
        xL, xLd = (1 - f) * u[15] + f * u[16], (1 - f) * u[17] + f * u[18]
        Ps, Pt = (1 - f) * u[19] + f * u[20], (1 - f) * u[21] + f * u[22]
        Qv = programmable_valve_flows(P[0], P[1], Ps, Pt, xs, r.valves, r.dPt)
        Q1, Q2 = chamber_flows(Qv)
        V1, V2 = chamber_volumes(xL, r.cylinder)
        return ca.vertcat(*pressure_rates(Q1, Q2, V1, V2, r.cylinder, r.fluid.beta, xLd))

    def _build(self) -> None:
        lay, n_sub = self.layout, self.n_sub
        P = ca.SX.sym("P", 2)
        u = ca.SX.sym("u", N_IN)
        p = ca.SX.sym("p", lay.size)
        c = ca.SX.sym("c", 3 * (n_sub + 1))
        r = _symbolic_rig(self.rig, lay, p)
        h = self.dt / n_sub
        gam = 1.0 + 1.0 / math.sqrt(2.0)
        Pv = ca.SX.sym("Pv", 2)
        y = P
        for m in range(n_sub):
            f0s = self._rhs(Pv, m, u, r, c)
            fj = ca.Function("fj", [Pv, u, p, c], [f0s, ca.jacobian(f0s, Pv)])
            f0, J = fj(y, u, p, c)
            W = ca.SX.eye(2) - gam * h * J
            k1 = ca.solve(W, f0)
            f1 = ca.Function("f1", [Pv, u, p, c], [self._rhs(Pv, m + 1, u, r, c)])(
                y + h * k1, u, p, c)
            k2 = ca.solve(W, f1 - 2.0 * k1)
            y = y + 1.5 * h * k1 + 0.5 * h * k2
        step = ca.Function("pv_pstep", [P, u, p, c], [y])
        # Sensitivity step: z = [P (2), vec(S) (2 x (2 + np))], S = d P / d [P0, p].
        ns = 2 * (2 + lay.size)
        z = ca.SX.sym("z", 2 + ns)
        S = ca.reshape(z[2:], 2, 2 + lay.size)
        Pn = step(z[:2], u, p, c)
        A = ca.jacobian(Pn, z[:2])
        B = ca.jacobian(Pn, p)
        Sn = ca.horzcat(A @ S[:, :2], A @ S[:, 2:] + B)
        sstep = ca.Function("pv_psens", [z, u, p, c], [ca.vertcat(Pn, ca.vec(Sn))])
        L = self.L
        run = step.mapaccum("pv_prun", RUN_CHUNK)
        ints = step.mapaccum("pv_pint", L).map(CHUNK)
        sens = sstep.mapaccum("pv_psint", L).map(CHUNK)
        for name, fn in (("run", run), ("intervals", ints), ("sensitivities", sens)):
            self._fns[name] = compile_function(fn)[0]

    # ---------------------------------------------------------------- evaluation
    def run(self, P0: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Free-run pressures (2, m + 1) from ``P0`` over the inputs ``U`` (N_IN, m)."""
        m = U.shape[1]
        out = np.empty((2, m + 1))
        out[:, 0] = P0
        state = np.asarray(P0, dtype=float)
        fn = self._fns["run"]
        for a in range(0, m, RUN_CHUNK):
            Uc = U[:, a:a + RUN_CHUNK]
            k = Uc.shape[1]
            if k < RUN_CHUNK:
                Uc = np.hstack([Uc, np.repeat(Uc[:, -1:], RUN_CHUNK - k, axis=1)])
            Y = _call(fn, state, Uc, p, self.coef)
            out[:, a + 1:a + 1 + k] = Y[:, :k]
            state = Y[:, k - 1]
        return out

    def _chunks(self, name: str, P0s: np.ndarray, U: np.ndarray, p: np.ndarray
                ) -> np.ndarray:
        L, M = self.L, P0s.shape[1]
        fn = self._fns[name]
        outs = []
        for a in range(0, M, CHUNK):
            k = min(CHUNK, M - a)
            S0 = P0s[:, a:a + k]
            Uc = U[:, a * L:(a + k) * L]
            if k < CHUNK:
                S0 = np.hstack([S0, np.repeat(S0[:, -1:], CHUNK - k, axis=1)])
                Uc = np.hstack([Uc, np.repeat(Uc[:, -L:], CHUNK - k, axis=1)])
            outs.append(_call(fn, S0, Uc, p, self.coef)[:, :k * L])
        return np.hstack(outs)

    def intervals(self, P0s: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Pressures (2, M L) after each step of M intervals of L steps from ``P0s``."""
        return self._chunks("intervals", P0s, U, p)

    def sensitivities(self, P0s: np.ndarray, U: np.ndarray, p: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pressures (M L, 2), d P / d P0 (M L, 2, 2) and d P / d p (M L, 2, np)."""
        n_p = self.layout.size
        z0 = np.vstack([P0s, np.tile(np.concatenate([np.eye(2).ravel("F"),
                                                      np.zeros(2 * n_p)])[:, None],
                                     (1, P0s.shape[1]))])
        Z = self._chunks("sensitivities", z0, U, p)
        Pk = Z[:2].T
        S = Z[2:].T.reshape(-1, 2 + n_p, 2).transpose(0, 2, 1)
        return Pk, S[:, :, :2], S[:, :, 2:]


def _call(fn, *args) -> np.ndarray:
    """First output of a compiled (list of arrays) or CasADi (DM) function as an array."""
    out = fn(*args)
    if isinstance(out, list | tuple):
        out = out[0]
    return np.asarray(out, dtype=float)


# ------------------------------------------------------------------- estimation


def stretches(mask: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """Runs ``[a, b)`` of True in ``mask`` at least ``min_len`` long."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True) if b - a >= min_len]


@dataclass(frozen=True, eq=False)
class _Window:
    """One stretch cut into K intervals: inputs, measurements, interval starts."""

    U: np.ndarray  # (N_IN, K L)
    Y: np.ndarray  # (2, K L + 1) measured at the interval samples and the end
    K: int


def _windows(preps: Sequence[Prepared], L: int, rig: Rig, s1: Stage1Result
             ) -> list[_Window]:
    out = []
    for prep in preps:
        U_all = model_inputs(prep)
        Y_all = np.vstack([prep.P1, prep.P2])
        k_max = max(1, int(round(WINDOW_MAX_S / (L * prep.dt))))
        # As in stage 1, no sample with a valve open beyond its highest identified knot.
        usable = prep.mask & ~beyond_identified(prep.x, s1.deadbands, s1.free, rig)
        for a0, b in stretches(usable, L + 1):
            for a in range(a0, b - L, k_max * L):
                K = min(k_max, (b - 1 - a) // L)
                if K < 1:
                    continue
                e = a + K * L
                out.append(_Window(U=U_all[:, a:e], Y=Y_all[:, a:e + 1], K=K))
    return out


@dataclass(frozen=True)
class Parametrisation:
    """p = p0 + M theta with bounds on theta (see module docstring)."""

    p0: np.ndarray
    M: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    theta0: np.ndarray
    names: tuple[str, ...]
    blocks: tuple[tuple[int, int, np.ndarray], ...]  # (valve, first theta index, TL)


def parametrise(rig: Rig, layout: Layout, s1: Stage1Result) -> Parametrisation:
    """Free parameters of stage 2 from the stage-1 result and its free set."""
    free: FreeSet = s1.free
    p0 = layout.pack(0.0, s1.deadbands, [np.zeros(len(g)) for g in layout.grids])
    cols: list[np.ndarray] = []
    lb, ub, th0, names, blocks = [], [], [], [], []
    k_nom_max = max(max(v.K) for v in rig.valves)
    e = np.zeros(layout.size)
    e[0] = s1.beta
    cols.append(e)
    lb.append(0.5)
    ub.append(2.0)
    th0.append(1.0)
    names.append("beta")
    for i, v in enumerate(rig.valves):
        sl = layout.knot_slice(i)
        if free.n_free(i) == 0:
            p0[1 + i] = v.deadband
            p0[sl] = np.asarray(v.K[1:], dtype=float)
            continue
        if not s1.deadband_identified[i]:
            p0[1 + i] = s1.deadbands[i]
            continue
        e = np.zeros(layout.size)
        e[1 + i] = 1.0
        cols.append(e)
        p0[1 + i] = 0.0
        lo = max(v.v_min, s1.deadbands[i] - DB_BOUND)
        hi = min(v.v_max - v.opening_grid[1], s1.deadbands[i] + DB_BOUND)
        lb.append(lo)
        ub.append(hi)
        th0.append(s1.deadbands[i])
        names.append(f"db{i + 1}")
    for i, v in enumerate(rig.valves):
        if free.n_free(i) == 0:
            continue
        sl = layout.knot_slice(i)
        TL = knot_map(v.opening_grid, free.knots[i], flat_above=False) @ increment_map(
            free.n_free(i))
        # Knots above the highest identified one: their model values, held fixed.
        above = ~np.any(TL != 0.0, axis=1)
        above[0] = False
        filled = np.asarray(fill_table(v, np.asarray(s1.K[i]), free.knots[i], True))
        p0[sl] = np.where(above[1:], filled[1:], 0.0)
        start = len(cols)
        kf = np.asarray(s1.K[i], dtype=float)[[j for j, f in enumerate(free.knots[i]) if f]]
        d0 = np.diff(np.concatenate([[0.0], kf])) / K_SCALE
        for c in range(TL.shape[1]):
            e = np.zeros(layout.size)
            e[sl] = TL[1:, c] * K_SCALE
            cols.append(e)
            lb.append(0.0)
            ub.append(K_MAX_FACTOR * k_nom_max / K_SCALE)
            th0.append(max(float(d0[c]), 0.0))
            names.append(f"v{i + 1}.d{c + 1}")
        blocks.append((i, start, TL))
    M = np.column_stack(cols)
    th0 = np.clip(np.array(th0), np.array(lb), np.array(ub))
    return Parametrisation(p0=p0, M=M, lb=np.array(lb), ub=np.array(ub), theta0=th0,
                           names=tuple(names), blocks=tuple(blocks))


@dataclass(frozen=True)
class Stage2Result:
    """Result of the output-error stage: the parameter vector p (:class:`Layout`), its
    covariance (Pa, V, m^3/s/sqrt(Pa) squared), the free parameters theta of the
    :class:`Parametrisation` and their covariance, the residual RMS of P1, P2 (Pa) and fit %
    on the identification data, the iterations and the samples used."""

    p: np.ndarray
    cov_p: np.ndarray
    theta: np.ndarray
    cov_theta: np.ndarray
    rms: tuple[float, float]
    fit: tuple[float, float]
    iterations: int
    n_samples: int
    converged: bool


def _evaluate(model: PressureModel, wins: list[_Window], S: list[np.ndarray],
              p: np.ndarray, U: np.ndarray) -> tuple[float, float, list[np.ndarray]]:
    """Merit parts: residual SS (scaled), defect SS (scaled) and the simulated ends;
    ``U`` is the inputs of all windows side by side."""
    L = model.L
    P0s = np.hstack(S)
    Psim = model.intervals(P0s, U, p)
    rss = dss = 0.0
    col = 0
    ends = []
    for w, s in zip(wins, S, strict=True):
        ps = Psim[:, col * L:(col + w.K) * L].reshape(2, w.K, L)
        col += w.K
        # residuals: state at the interval start, then the simulated samples 1..L-1
        sim = np.concatenate([s[:, :, None], ps[:, :, :-1]], axis=2).reshape(2, -1)
        r = (sim - w.Y[:, :w.K * L]) * RES_SCALE
        rss += float((r * r).sum())
        if w.K > 1:
            d = (ps[:, :-1, -1] - s[:, 1:]) * RES_SCALE
            dss += float((d * d).sum())
        ends.append(ps[:, :, -1])
    return rss, dss, ends


def output_error(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result,
                 model: PressureModel | None = None, progress=None
                 ) -> tuple[Stage2Result, Parametrisation]:
    """Refine stage 1 by multiple-shooting output error (see module docstring)."""
    dt = float(np.median([p.dt for p in preps]))
    model = model or PressureModel(rig, dt)
    L = model.L
    par = parametrise(rig, model.layout, s1)
    wins = _windows(preps, L, rig, s1)
    if not wins:
        raise InputError("identify: no usable stretch of at least "
                         f"{INTERVAL_S:g} s (without cavitation) in "
                         + ", ".join(p.path.name for p in preps))
    theta = par.theta0.copy()
    p = par.p0 + par.M @ theta
    U = np.hstack([w.U for w in wins])
    n_res_total = 2 * sum(w.K * L for w in wins)
    # Shooting states: the measured pressures at the interval starts.
    S = [w.Y[:, :w.K * L:L].copy() for w in wins]
    n_th = theta.size
    lam = 1e-3
    rss, dss, _ = _evaluate(model, wins, S, p, U)
    merit = rss + DEFECT_WEIGHT * dss
    it = 0
    converged = False
    H = np.eye(n_th)
    for it in range(1, MAX_ITER + 1):
        Pk, Sx, Sp = model.sensitivities(np.hstack(S), U, p)
        St = Sp @ par.M  # (M L, 2, n_th)
        Hq = np.zeros((n_th, n_th))
        gq = np.zeros(n_th)
        win_data = []
        col = 0
        for w, s in zip(wins, S, strict=True):
            K = w.K
            a = np.zeros(2)
            B = np.eye(2)
            D = np.zeros((2, n_th))
            Hww = np.zeros((2, 2))
            Hwt = np.zeros((2, n_th))
            gw = np.zeros(2)
            recs = []
            for k in range(K):
                sl = slice((col + k) * L, (col + k + 1) * L)
                sx = Sx[sl]
                st_ = St[sl]
                pk = Pk[sl]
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
                gw += Jw2.T @ e2
                Hq += Jt2.T @ Jt2
                gq += Jt2.T @ e2
                recs.append((a.copy(), B.copy(), D.copy()))
                if k < K - 1:
                    c_def = pk[-1] - s[:, k + 1]
                    a = c_def + sx[-1] @ a
                    B = sx[-1] @ B
                    D = sx[-1] @ D + st_[-1]
            col += K
            Hinv = np.linalg.inv(Hww + 1e-12 * np.eye(2))
            Hq -= Hwt.T @ Hinv @ Hwt
            gq -= Hwt.T @ Hinv @ gw
            win_data.append((Hinv, Hwt, gw, recs))
        H = Hq
        if it == 1:
            # Parameters the output error hardly determines keep their stage-1 values.
            keep = _determined(H, rss, n_res_total, theta, par, L)
            if not keep.all():
                par, theta = _freeze(par, theta, keep)
                H, gq = H[np.ix_(keep, keep)], gq[keep]
                win_data = [(Hinv, Hwt[:, keep], gw, [(a, B, D[:, keep]) for a, B, D in recs])
                            for Hinv, Hwt, gw, recs in win_data]
                n_th = theta.size
        accepted = False
        for _ in range(6):
            dth = _bounded_step(H, gq, lam, theta, par.lb, par.ub)
            dS = []
            for (Hinv, Hwt, gw, recs) in win_data:
                ds1 = -Hinv @ (gw + Hwt @ dth)
                dS.append(np.column_stack([a + B @ ds1 + D @ dth for a, B, D in recs]))
            # Backtracking on the whole step (parameters, shooting states, defects).
            for alpha in (1.0, 0.5, 0.25):
                th_new = theta + alpha * dth
                p_new = par.p0 + par.M @ th_new
                S_new = [s + alpha * d for s, d in zip(S, dS, strict=True)]
                rss_n, dss_n, _ = _evaluate(model, wins, S_new, p_new, U)
                merit_n = rss_n + DEFECT_WEIGHT * dss_n
                if merit_n < merit:
                    accepted = True
                    break
            if accepted:
                break
            lam *= 10.0
        if not accepted:
            converged = True
            break
        rel = (merit - merit_n) / merit
        theta, p, S, merit, rss, dss = th_new, p_new, S_new, merit_n, rss_n, dss_n
        lam = max(lam / 3.0, 1e-7)
        if progress is not None:
            rms = math.sqrt(rss / U.shape[1] / 2) / RES_SCALE
            progress(f"output error iteration {it}: rms {rms:.0f} Pa")
        if rel < TOL:
            converged = True
            break
    # Covariance of theta from the condensed Gauss-Newton matrix, then of p.
    n_res = 2 * sum(w.K * L for w in wins)
    dof = max(1, n_res - n_th - 2 * len(wins))
    s2 = rss / dof
    cov_th = s2 * np.linalg.pinv(H)
    cov_p = par.M @ cov_th @ par.M.T
    # Fit on the identification data (the multiple-shooting trajectories).
    Psim = model.intervals(np.hstack(S), U, p)
    sims, meas = [], []
    col = 0
    for w, s in zip(wins, S, strict=True):
        ps = Psim[:, col * L:(col + w.K) * L].reshape(2, w.K, L)
        col += w.K
        sims.append(np.concatenate([s[:, :, None], ps[:, :, :-1]], axis=2).reshape(2, -1))
        meas.append(w.Y[:, :w.K * L])
    sim, mea = np.hstack(sims), np.hstack(meas)
    rms = tuple(float(np.sqrt(np.mean((sim[i] - mea[i]) ** 2))) for i in range(2))
    fit = tuple(nrmse_fit(mea[i], sim[i]) for i in range(2))
    return Stage2Result(p=p, cov_p=cov_p, theta=theta, cov_theta=cov_th, rms=rms, fit=fit,
                        iterations=it, n_samples=int(mea.shape[1]),
                        converged=converged), par


def _determined(H: np.ndarray, rss: float, n_res: int, theta: np.ndarray,
                par: Parametrisation, L: int) -> np.ndarray:
    """Which free parameters the output error determines (see :data:`FREEZE_REL`)."""
    d = np.diag(H)
    informed = d > 1e-12 * d.max()  # a parameter without data has no curvature at all
    cov = np.zeros_like(H)
    sub = np.ix_(informed, informed)
    cov[sub] = rss / max(1, n_res - theta.size) * np.linalg.pinv(H[sub])
    se = np.where(informed, np.sqrt(np.maximum(np.diag(cov), 0.0)) * math.sqrt(L), np.inf)
    keep = np.ones(theta.size, dtype=bool)
    for c, name in enumerate(par.names):
        if name.startswith("db"):
            keep[c] = se[c] <= FREEZE_DB
        elif ".d" in name:
            keep[c] = se[c] <= FREEZE_REL * max(abs(theta[c]), 1e-3)
    return keep


def _freeze(par: Parametrisation, theta: np.ndarray, keep: np.ndarray
            ) -> tuple[Parametrisation, np.ndarray]:
    """The parametrisation with the parameters not in ``keep`` fixed at ``theta``."""
    drop = ~keep
    p0 = par.p0 + par.M[:, drop] @ theta[drop]
    new = Parametrisation(p0=p0, M=par.M[:, keep], lb=par.lb[keep], ub=par.ub[keep],
                          theta0=theta[keep], names=tuple(n for n, k in zip(par.names, keep,
                                                                          strict=True) if k),
                          blocks=par.blocks)
    return new, theta[keep]


def nrmse_fit(y: np.ndarray, yhat: np.ndarray) -> float:
    """NRMSE fit % = 100 (1 - ||y - yhat|| / ||y - mean y||)."""
    den = float(np.linalg.norm(y - np.mean(y)))
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den)) if den > 0 else float("nan")


def _bounded_step(H: np.ndarray, g: np.ndarray, lam: float, theta: np.ndarray,
                  lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """argmin 0.5 d^T (H + lam diag H) d + g^T d with lb <= theta + d <= ub."""
    dg = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
    scale = 1.0 / np.sqrt(dg)
    Hs = H * np.outer(scale, scale) + lam * np.eye(len(g))
    gs = g * scale
    c = cho_factor(Hs + 1e-12 * np.eye(len(g)))
    R = np.triu(c[0]) if not c[1] else np.triu(c[0].T)
    rhs = -cho_solve(c, gs)
    lo = (lb - theta) / scale
    hi = (ub - theta) / scale
    lo = np.minimum(lo, 0.0)
    hi = np.maximum(hi, 0.0)
    res = lsq_linear(R, R @ rhs, bounds=(lo, hi), method="bvls")
    return res.x * scale

"""The chamber continuity equations of stage 1 as a weighted least-squares problem.

With the cylinder as a flow meter, Eqs. (3)-(4) give for every usable sample

    A1 xLd = -(1/beta + alpha0 a(P1)) V1 dP1 + Qv2 - Qv1 - Qv3       (head chamber)
   -A2 xLd = -(1/beta + alpha0 a(P2)) V2 dP2 + Qv3 + Qv4 - Qv5       (rod chamber)

with ``Qv_i = K_i(x_i - db_i) reg_sqrt(dP_i)`` linear in the knots of the table and
``1/beta + alpha0 a(P)`` the compliance of the oil with its entrained air
(:func:`~pvtool.model.fluid.air_compliance` ``a``), linear in ``1/beta`` and
``alpha0``. The
logs are stacked (:func:`stack`), the regressors of each valve's knots filtered like the
measured sides (:func:`valve_basis`), and for fixed deadbands and a free set
(:class:`~pvtool.identify.estimation.knots.FreeSet`) the normal equations of the weighted problem
in ``[beta0 / beta, alpha0 / AIR_SCALE, knot increments]`` are assembled block by
block (:class:`Problem`) and solved with non-negative increments (:func:`nnls_normal`).
The stage itself is :mod:`~pvtool.identify.estimation.equation_error` (the excitation and
standard-error rules) with :mod:`~pvtool.identify.estimation.deadbands` (the deadband
search).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d
from scipy.optimize import nnls

from pvtool.errors import InputError
from pvtool.identify.estimation.knots import (
    K_SCALE,
    FreeSet,
    beyond_identified,
    increment_map,
    knot_map,
)
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.settings import EquationErrorSettings
from pvtool.model.fluid import air_expansion
from pvtool.model.params import Rig
from pvtool.model.valves import (
    FLOW_INCIDENCE,
    reg_sqrt,
    table_basis_rows,
    valve_pressure_drops,
)

#: Unit of the air column of stage 1 (and of stage 2's alpha0 parameter), -.
AIR_SCALE = 1.0e-4
#: Columns before the knot increments: u = beta0 / beta and alpha0 / AIR_SCALE.
N_HEAD = 2

#: Head-chamber (0) and rod-chamber (1) equation signs of each valve's flow: Eq. (4)'s
#: incidence, with the rod equation written for -Q2 (see the module docstring).
VALVE_SIGNS = tuple(zip(FLOW_INCIDENCE[0], (0.0 - s for s in FLOW_INCIDENCE[1]), strict=True))


@dataclass(frozen=True, eq=False)
class Stacked:
    """The identification logs stacked (usable samples only where noted).

    ``y`` (2, n): left-hand sides [A1 xLd, -A2 xLd] (m^3/s); ``c_beta`` (2, n): regressors
    of 1/beta [-V1 dP1, -V2 dP2] (m^3 Pa/s); ``c_air`` (2, n): regressors of alpha0, ``-V
    a(P) dP/dt`` at P1, P2 as ``V d/dt (P_atm/p)^(1/n_air)`` (m^3/s); ``rs`` (5, n):
    reg_sqrt of the valve pressure drops; ``dp`` (5, n): the drops (Pa); ``x`` (5, n):
    openings (V); ``mask`` (n,): usable; ``window``, ``kernel``: the Savitzky-Golay window
    (samples) and smoothing kernel (all logs share the sample time ``dt``, s).
    """

    y: np.ndarray
    c_beta: np.ndarray
    c_air: np.ndarray
    rs: np.ndarray
    dp: np.ndarray
    x: np.ndarray
    mask: np.ndarray
    window: int
    kernel: np.ndarray
    dt: float


def stack(preps: Sequence[Prepared], rig: Rig) -> Stacked:
    """Stack preprocessed logs and compute the sides of the equations.

    The logs must share their sample time (within 1%): the filters are the same.
    """
    dts = [p.dt for p in preps]
    if max(dts) > 1.01 * min(dts):
        raise InputError("identification logs have different sample times: "
                         + ", ".join(f"{p.path.name} {p.dt * 1e3:.4g} ms" for p in preps)
                         + "; resample them to one rate")
    c = rig.cylinder
    ys, cbs, cas, rss, dps, xs, masks = [], [], [], [], [], [], []
    n_air = rig.fluid.n_air
    for p in preps:
        ys.append(np.vstack([c.A1 * p.xLd, -c.A2 * p.xLd]))
        cbs.append(np.vstack([-p.V1 * p.dP1, -p.V2 * p.dP2]))
        # -V a(P) dP/dt = V d/dt (P_atm/p)^(1/n): the filtered derivative of the air's
        # expansion, exact under the filter as the other sides (a(P) varies fast at low P)
        cas.append(np.vstack([p.V1 * p.sg.smooth(air_expansion(p.P1, n_air), 1, p.dt),
                              p.V2 * p.sg.smooth(air_expansion(p.P2, n_air), 1, p.dt)]))
        dp = np.vstack(valve_pressure_drops(p.P1, p.P2, p.Ps, p.Pt))
        rss.append(reg_sqrt(dp, rig.dPt))
        dps.append(dp)
        xs.append(p.x)
        masks.append(p.mask)
    window = preps[0].window
    return Stacked(y=np.hstack(ys), c_beta=np.hstack(cbs), c_air=np.hstack(cas),
                   rs=np.hstack(rss),
                   dp=np.hstack(dps), x=np.hstack(xs), mask=np.concatenate(masks),
                   window=window,
                   kernel=preps[0].sg.kernel(), dt=float(np.median(dts)))


def dilate(flags: np.ndarray, h: int) -> np.ndarray:
    """``flags`` widened by ``h`` samples on each side."""
    return np.convolve(flags.astype(np.float64), np.ones(2 * h + 1), mode="same") > 0.5


def valve_basis(st: Stacked, i: int, grid: Sequence[float], db: float,
                rows: np.ndarray) -> np.ndarray:
    """Filtered regressors of valve ``i``'s knots 1..n-1 at ``rows``, shape (n_knots - 1,
    len(rows)): S-G smoothing of ``table_basis(x_i - db) * reg_sqrt(dP_i)``.

    Computed only near the samples where the valve is open (elsewhere the regressors are
    zero); ``rows`` must be usable samples (away from the ends of each log).
    """
    h = st.window // 2
    open_ = st.x[i] > db
    out = np.zeros((len(grid) - 1, len(rows)))
    if not open_.any():
        return out
    near = dilate(open_, h)
    ext = np.flatnonzero(dilate(near, h))
    W = table_basis_rows(st.x[i, ext] - db, tuple(grid))
    W *= st.rs[i, ext]
    W = convolve1d(W, st.kernel, axis=1, mode="constant")
    pos = np.searchsorted(ext, rows)
    pos = np.minimum(pos, ext.size - 1)
    hit = (ext[pos] == rows) & near[rows]
    out[:, hit] = W[:, pos[hit]]
    return out


def knot_samples(st: Stacked, i: int, db: float, rig: Rig, settings: EquationErrorSettings
                 ) -> np.ndarray:
    """Number of usable samples informing each knot of valve ``i`` with deadband ``db``
    (V): the samples where the knot's basis weight is at least ``knot_weight_min`` at a
    pressure drop above ``dp_min_factor`` times the rig's dPt (index 0..n-1; 0 for knot 0
    and for knots beyond the valve's range, ``db + grid > v_max``, which no command
    reaches)."""
    grid, v_max = rig.valves[i].opening_grid, rig.valves[i].v_max
    s = st.x[i] - db
    W = table_basis_rows(s, tuple(grid))
    ok = st.mask & (np.abs(st.dp[i]) > settings.dp_min_factor * rig.dPt)
    counts = ((W >= settings.knot_weight_min) & ok).sum(axis=1)
    counts[db + np.asarray(grid[1:]) > v_max + 1e-9] = 0  # beyond the valve's range
    return np.concatenate([[0], counts]).astype(int)


def knot_counts(st: Stacked, rig: Rig, dbs: Sequence[float], settings: EquationErrorSettings
                ) -> list[np.ndarray]:
    """Per valve and knot, the samples that inform it with the deadbands ``dbs`` (V;
    :func:`knot_samples`)."""
    return [knot_samples(st, i, dbs[i], rig, settings) for i in range(len(rig.valves))]


@dataclass(frozen=True, eq=False)
class NormalEquations:
    """Normal equations of the weighted problem in [u_beta, u_air, increments...]: G, h, the
    weighted rhs sum of squares, the column blocks (valve, first column, TL), the number
    of rows, and what is needed to predict the left-hand sides."""

    G: np.ndarray
    h: np.ndarray
    bb: float
    blocks: tuple[tuple[int, int, np.ndarray], ...]
    n_rows: int
    R: dict
    y: np.ndarray
    rows: np.ndarray


class Problem:
    """Assembles and solves the weighted NNLS for given deadbands and free set.

    Unknowns: ``u = beta0 / beta``, ``alpha0 / AIR_SCALE`` and the knot increments
    (units of :data:`K_SCALE`) of every identified valve; the normal equations are
    assembled block by block from the per-valve regressors (the design matrix is never
    formed). ``settings``: stage 1's, which the searches on the problem use.
    """

    def __init__(self, st: Stacked, rig: Rig, weights: tuple[float, float],
                 settings: EquationErrorSettings) -> None:
        self.st, self.rig, self.settings = st, rig, settings
        self.rows = np.flatnonzero(st.mask)  # usable rows (before the beyond-top rule)
        self.weights = weights
        self.beta0 = rig.fluid.beta

    def heads(self, rows: np.ndarray) -> list[np.ndarray]:
        """The regressors (2, len(rows)) of the :data:`N_HEAD` columns before the knots:
        of ``beta0 / beta`` and of ``alpha0 / AIR_SCALE``."""
        return [self.st.c_beta[:, rows] / self.beta0, self.st.c_air[:, rows] * AIR_SCALE]

    def assemble(self, dbs: Sequence[float], free: FreeSet) -> NormalEquations:
        """Normal equations for deadbands ``dbs`` and the free set ``free``."""
        st, rig = self.st, self.rig
        rows = self.rows[~beyond_identified(st.x[:, self.rows], dbs, free, rig)]
        w = np.array(self.weights)
        y = st.y[:, rows].copy()
        hd = self.heads(rows)
        R: dict[int, np.ndarray] = {}
        blocks = []
        col = N_HEAD
        for i, valve in enumerate(rig.valves):
            B = valve_basis(st, i, valve.opening_grid, dbs[i], rows)
            if free.n_free(i) == 0:
                y -= np.array(VALVE_SIGNS[i])[:, None] * (np.asarray(valve.K[1:]) @ B)
                continue
            TL = knot_map(valve.opening_grid, free.knots[i]) @ increment_map(free.n_free(i))
            R[i] = (TL[1:].T @ B) * K_SCALE
            blocks.append((i, col, TL))
            col += TL.shape[1]
        n = col
        G = np.zeros((n, n))
        h = np.zeros(n)
        w2 = w * w
        for a in range(N_HEAD):
            for b in range(N_HEAD):
                G[a, b] = float(sum(w2[e] * hd[a][e] @ hd[b][e] for e in range(2)))
            h[a] = float(sum(w2[e] * hd[a][e] @ y[e] for e in range(2)))
        for i, ci, TLi in blocks:
            si = np.array(VALVE_SIGNS[i])
            sl_i = slice(ci, ci + TLi.shape[1])
            for a in range(N_HEAD):
                G[a, sl_i] = R[i] @ sum(w2[e] * si[e] * hd[a][e] for e in range(2))
                G[sl_i, a] = G[a, sl_i]
            h[sl_i] = R[i] @ sum(w2[e] * si[e] * y[e] for e in range(2))
            for k, ck, TLk in blocks:
                if ck < ci:
                    continue
                sk = np.array(VALVE_SIGNS[k])
                f = float(sum(w2[e] * si[e] * sk[e] for e in range(2)))
                if f == 0.0:
                    continue
                sl_k = slice(ck, ck + TLk.shape[1])
                G[sl_i, sl_k] = f * (R[i] @ R[k].T)
                G[sl_k, sl_i] = G[sl_i, sl_k].T
        bb = float(sum(w2[e] * y[e] @ y[e] for e in range(2)))
        return NormalEquations(G=G, h=h, bb=bb, blocks=tuple(blocks),
                               n_rows=2 * rows.size, R=R, y=y, rows=rows)

    def predict(self, nm: NormalEquations, sol: np.ndarray) -> np.ndarray:
        """Predicted left-hand sides (2, m) (unweighted, fixed valves removed)."""
        out = sum(c * s for c, s in zip(self.heads(nm.rows), sol[:N_HEAD], strict=True))
        for i, c, TL in nm.blocks:
            flow = sol[c:c + TL.shape[1]] @ nm.R[i]
            out = out + np.array(VALVE_SIGNS[i])[:, None] * flow
        return out


def nnls_normal(G: np.ndarray, h: np.ndarray, bb: float) -> tuple[np.ndarray, float]:
    """Non-negative least squares ``min ||A x - b||^2, x >= 0`` from its normal equations.

    Parameters
    ----------
    G, h : numpy.ndarray
        ``A^T A`` and ``A^T b``.
    bb : float
        ``b^T b``.

    Returns
    -------
    x : numpy.ndarray
        The solution (the units of the columns of ``A``).
    ss : float
        The residual sum of squares (the unit of ``b``, squared), at least 0.
    """
    scale = np.sqrt(np.maximum(np.diag(G), 1e-300))
    Gs = G / np.outer(scale, scale)
    hs = h / scale
    R = np.linalg.cholesky(Gs + 1e-12 * np.eye(len(hs))).T
    z, _ = nnls(R, np.linalg.solve(R.T, hs), maxiter=50 * len(hs))
    sol = z / scale
    ss = float(bb - 2.0 * sol @ h + sol @ G @ sol)
    return sol, max(ss, 0.0)


def unpack_solution(sol: np.ndarray, blocks: Sequence[tuple[int, int, np.ndarray]],
                    rig: Rig, beta0: float) -> tuple[float, list[np.ndarray]]:
    """beta and the tables from a solution of :class:`Problem`.

    Parameters
    ----------
    sol : numpy.ndarray
        ``[beta0 / beta, increments (units of K_SCALE)...]``.
    blocks : sequence of (int, int, numpy.ndarray)
        Valve, first column and knot map of each estimated valve
        (:attr:`NormalEquations.blocks`).
    rig : Rig
        The rig (nominal tables of the other valves).
    beta0 : float
        The nominal beta, Pa.

    Returns
    -------
    beta : float
        Pa.
    K : list of numpy.ndarray
        The table of every valve, m^3/s/sqrt(Pa).
    """
    beta = beta0 / max(sol[0], 1e-12)  # alpha0: :func:`air_of`
    K = [np.asarray(v.K, dtype=float) for v in rig.valves]
    for i, col, TL in blocks:
        n = TL.shape[1]
        K[i] = TL @ (sol[col:col + n] * K_SCALE)
    return beta, K


def air_of(sol: np.ndarray) -> float:
    """alpha0 (-) of a solution of :class:`Problem`."""
    return float(sol[1] * AIR_SCALE)


def standard_errors(nm: NormalEquations, sol: np.ndarray, ss: float, rig: Rig,
                    beta0: float) -> tuple[float, list[np.ndarray], float]:
    """Standard errors from ``sigma^2 (A^T A)^-1``, ``sigma^2 = ss / (rows - unknowns)``.

    Parameters
    ----------
    nm : NormalEquations
        The normal equations ``A^T A`` of the solution.
    sol : numpy.ndarray
        The solution.
    ss : float
        Its residual sum of squares.
    rig : Rig
        The rig (number of knots per valve).
    beta0 : float
        The nominal beta, Pa.

    Returns
    -------
    beta_se : float
        Standard error of beta, Pa.
    ses : list of numpy.ndarray
        Standard error of every knot, m^3/s/sqrt(Pa) (0 for the valves not estimated).
    alpha0_se : float
        Standard error of alpha0, -.
    """
    dof = max(1, nm.n_rows - len(sol))
    cov = ss / dof * np.linalg.pinv(nm.G)
    u = max(sol[0], 1e-12)
    beta_se = float(beta0 / u**2 * np.sqrt(cov[0, 0]))
    ses = [np.zeros(len(v.K)) for v in rig.valves]
    for i, col, TL in nm.blocks:
        n = TL.shape[1]
        C = cov[col:col + n, col:col + n] * K_SCALE**2
        ses[i] = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", TL, C, TL), 0.0))
    return beta_se, ses, float(AIR_SCALE * np.sqrt(max(cov[1, 1], 0.0)))

"""Stage 1 of identification: equation error on the chamber continuity equations.

With the cylinder as a flow meter (DESIGN.md §5), for every usable sample

    A1 xLd = -(1/beta) V1 dP1 + Qv2 - Qv1 - Qv3               (head chamber)
   -A2 xLd = -(1/beta) V2 dP2 + Qv3 + Qv4 - Qv5               (rod chamber)

and ``Qv_i = K_i(x_i - db_i) reg_sqrt(dP_i)`` is linear in the knots of the table
(:func:`pvtool.model.valves.table_basis`). So for fixed deadbands the two equations
are linear in ``[1/beta, knots]``. Written with knot *increments* ``d >= 0`` (``K_j =
sum of d up to j``), non-negative monotone tables are a non-negative least squares
problem, solved on the normal equations. Every regressor and both sides are filtered by
the same Savitzky-Golay filter (a linear filter applied to an equation that holds at
every instant keeps it exact), and the two equations are weighted by the inverse of their
residual standard deviations.

Deadbands: a search per valve (coarse grid of :data:`DB_COARSE` V over
:data:`DB_RANGE` V around the nominal value, then :data:`DB_FINE` V), each candidate
scored by re-fitting that valve's knots with the rest fixed, in block-coordinate sweeps,
each followed by a joint refit. A candidate whose table starts flat (``K[j] <``
:data:`FIRST_SEGMENT_MIN` ``K[j+1]`` for a knot up to :data:`START_CHECK_V` V) is
rejected: it is nearly the same map with the deadband a grid step too low.

Excitation: a knot ``j`` of valve ``i`` is informed by the samples where its basis
weight is at least :data:`KNOT_WEIGHT_MIN` and the valve's pressure drop exceeds
:data:`DP_MIN_FACTOR` ``dPt``; with fewer than :data:`KNOT_SECONDS_MIN` seconds of such
samples, or a relative standard error (scaled by the square root of the filter window,
over which the filtered residuals are correlated) above :data:`KNOT_REL_STDERR_MAX`, or
beyond the valve's range (deadband + grid point > ``v_max``), the knot is not
identified. Unidentified knots between identified ones follow the linear interpolation
of their neighbours, those below the lowest identified knot the line from 0 to it; those
above the highest one keep their nominal value in the model (raised to the highest
identified knot where needed to stay monotone), and the samples where a valve is open
beyond its highest identified knot are left out of the fits (:func:`beyond_identified`):
the table is not known there, and assuming a shape would bias the deadband and the
identified knots. A valve opened
beyond its deadband for less than :data:`VALVE_SECONDS_MIN` s is not identified at all:
it keeps its nominal map and deadband. A deadband is identified only when its first
knot is informed (data just above the deadband); otherwise the nominal deadband is kept
and the table is fitted above it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d
from scipy.optimize import nnls
from scipy.signal import savgol_coeffs

from pvtool.errors import InputError
from pvtool.identify.preprocess import SG_ORDER, Prepared
from pvtool.model.params import Rig, Valve
from pvtool.model.valves import FLOW_INCIDENCE, reg_sqrt, table_basis, valve_pressure_drops

#: Scale of the knot increments in the solver, m^3/s/sqrt(Pa).
K_SCALE = 1.0e-7
#: Smallest basis weight for a sample to count for a knot.
KNOT_WEIGHT_MIN = 0.25
#: Pressure drop (in units of the rig's dPt) above which a sample counts for a knot.
DP_MIN_FACTOR = 2.0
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
#: Smallest ratio K[j] / K[j+1] of a valid table for the knots up to START_CHECK_V:
#: a flatter start means the deadband is set too low (the table and the deadband trade
#: off otherwise: a table that stays near zero for a grid step is the same map with the
#: deadband one step higher).
FIRST_SEGMENT_MIN = 0.1
START_CHECK_V = 3.0
#: Block-coordinate sweeps of the deadband search.
DB_SWEEPS = 2
#: Every how many samples are used while scoring deadband candidates.
DB_STRIDE = 2

#: Head-chamber (0) and rod-chamber (1) equation signs of each valve's flow: Eq. (4)'s
#: incidence, with the rod equation written for -Q2 (see the module docstring).
VALVE_SIGNS = tuple(zip(FLOW_INCIDENCE[0], (0.0 - s for s in FLOW_INCIDENCE[1]), strict=True))


@dataclass(frozen=True)
class FreeSet:
    """Which valves and knots are estimated.

    ``valves[i]``: valve i is identified; ``knots[i][j]``: knot j of valve i is a free
    parameter (knot 0 never is: K[0] = 0 by definition of the deadband).
    """

    valves: tuple[bool, ...]
    knots: tuple[tuple[bool, ...], ...]

    def n_free(self, i: int) -> int:
        """Number of free knots of valve ``i`` (0 when it is not identified)."""
        return sum(self.knots[i]) if self.valves[i] else 0


def knot_map(grid: Sequence[float], free: Sequence[bool], flat_above: bool = True
             ) -> np.ndarray:
    """Matrix T (n_grid x n_free) with K = T k_free (see module docstring); knots above
    the highest free one are held flat, or (``flat_above=False``) left out (zero rows)."""
    grid = np.asarray(grid, dtype=float)
    idx = [j for j, f in enumerate(free) if f]
    T = np.zeros((len(grid), len(idx)))
    if not idx:
        return T
    for c, j in enumerate(idx):
        T[j, c] = 1.0
    for j in range(1, len(grid)):
        if free[j]:
            continue
        lower = [c for c, jj in enumerate(idx) if jj < j]
        upper = [c for c, jj in enumerate(idx) if jj > j]
        if lower and upper:
            a, b = lower[-1], upper[0]
            ga, gb = grid[idx[a]], grid[idx[b]]
            lam = (grid[j] - ga) / (gb - ga)
            T[j, a], T[j, b] = 1.0 - lam, lam
        elif upper:
            b = upper[0]
            T[j, b] = grid[j] / grid[idx[b]]
        elif flat_above:
            T[j, lower[-1]] = 1.0
    return T


def increment_map(n: int) -> np.ndarray:
    """Lower-triangular ones (n x n): free knots = cumulative sums of increments."""
    return np.tril(np.ones((n, n)))


def fill_table(valve: Valve, K_fit: np.ndarray, free: Sequence[bool],
               identified: bool) -> tuple[float, ...]:
    """The model's table: ``K_fit`` where informed, nominal above the highest free knot
    (raised to keep the table monotone), nominal everywhere for an unidentified valve."""
    if not identified or not any(free):
        return tuple(float(k) for k in valve.K)
    top = max(j for j, f in enumerate(free) if f)
    K = np.array(K_fit, dtype=float)
    for j in range(top + 1, len(K)):
        K[j] = max(float(valve.K[j]), K[j - 1])
    K[0] = 0.0
    return tuple(float(k) for k in np.maximum.accumulate(np.maximum(K, 0.0)))


@dataclass(frozen=True, eq=False)
class Stacked:
    """The identification logs stacked (usable samples only where noted).

    ``y`` (2, n): left-hand sides [A1 xLd, -A2 xLd] (m^3/s); ``c_beta`` (2, n):
    regressors of 1/beta [-V1 dP1, -V2 dP2] (m^3 Pa/s); ``rs`` (5, n): reg_sqrt of the
    valve pressure drops; ``dp`` (5, n): the drops (Pa); ``x`` (5, n): openings (V);
    ``mask`` (n,): usable; ``seg`` (n,): log index; ``window``, ``kernel``: the
    Savitzky-Golay window (samples) and smoothing kernel (all logs share the sample time).
    """

    y: np.ndarray
    c_beta: np.ndarray
    rs: np.ndarray
    dp: np.ndarray
    x: np.ndarray
    mask: np.ndarray
    seg: np.ndarray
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
    ys, cbs, rss, dps, xs, masks, segs = [], [], [], [], [], [], []
    for k, p in enumerate(preps):
        ys.append(np.vstack([c.A1 * p.xLd, -c.A2 * p.xLd]))
        cbs.append(np.vstack([-p.V1 * p.dP1, -p.V2 * p.dP2]))
        dp = np.vstack(valve_pressure_drops(p.P1, p.P2, p.Ps, p.Pt))
        rss.append(reg_sqrt(dp, rig.dPt))
        dps.append(dp)
        xs.append(p.x)
        masks.append(p.mask)
        segs.append(np.full(p.n, k))
    window = preps[0].window
    return Stacked(y=np.hstack(ys), c_beta=np.hstack(cbs), rs=np.hstack(rss),
                   dp=np.hstack(dps), x=np.hstack(xs), mask=np.concatenate(masks),
                   seg=np.concatenate(segs), window=window,
                   kernel=savgol_coeffs(window, SG_ORDER), dt=float(np.median(dts)))


def _dilate(flags: np.ndarray, h: int) -> np.ndarray:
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
    near = _dilate(open_, h)
    ext = np.flatnonzero(_dilate(near, h))
    W = np.vstack(table_basis(st.x[i, ext] - db, tuple(grid))) * st.rs[i, ext]
    W = convolve1d(W, st.kernel, axis=1, mode="constant")
    pos = np.searchsorted(ext, rows)
    pos = np.minimum(pos, ext.size - 1)
    hit = (ext[pos] == rows) & near[rows]
    out[:, hit] = W[:, pos[hit]]
    return out


def knot_samples(st: Stacked, i: int, grid: Sequence[float], db: float,
                 dPt: float, v_max: float) -> np.ndarray:
    """Number of usable samples informing each knot (index 0..n-1; 0 for knot 0 and for
    knots beyond the valve's range, ``db + grid > v_max``, which no command reaches)."""
    s = st.x[i] - db
    W = np.vstack(table_basis(s, tuple(grid)))
    ok = st.mask & (np.abs(st.dp[i]) > DP_MIN_FACTOR * dPt)
    counts = ((W >= KNOT_WEIGHT_MIN) & ok).sum(axis=1)
    counts[db + np.asarray(grid[1:]) > v_max + 1e-9] = 0  # beyond the valve's range
    return np.concatenate([[0], counts]).astype(int)


@dataclass(frozen=True)
class Stage1Result:
    """Result of the equation-error stage.

    beta (Pa) and its standard error; deadbands (V, per valve); tables K (per valve,
    over the nominal grid, as fitted: the model's tables come from :func:`fill_table`);
    K_stderr per knot; the free set; knot_samples per valve and knot; the equation
    weights (1/(m^3/s)); fit % of the two equations on the identification data; which
    deadbands are identified (the others are nominal).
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


def top_opening(grid: Sequence[float], free: Sequence[bool]) -> float:
    """Opening above the deadband (V) of the highest free knot (0 if none)."""
    idx = [j for j, f in enumerate(free) if f]
    return float(grid[idx[-1]]) if idx else 0.0


def beyond_identified(x: np.ndarray, dbs: Sequence[float], free: FreeSet, rig: Rig,
                      skip: int | None = None) -> np.ndarray:
    """Samples where an identified valve is open beyond its highest identified knot.

    There the table is not known (it is not identified, and the fit must not assume a
    shape), so these samples are left out of both stages. ``x``: openings (5, n) in V;
    valve ``skip`` is not considered.
    """
    out = np.zeros(x.shape[1], dtype=bool)
    for i, v in enumerate(rig.valves):
        if i == skip or free.n_free(i) == 0:
            continue
        top = top_opening(v.opening_grid, free.knots[i])
        if top < v.opening_grid[-1]:
            out |= x[i] > dbs[i] + top
    return out


@dataclass(frozen=True, eq=False)
class _Normal:
    """Normal equations of the weighted problem in [u_beta, increments...]: G, h, the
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


class _Problem:
    """Assembles and solves the weighted NNLS for given deadbands and free set.

    Unknowns: ``u = beta0 / beta`` and the knot increments (units of :data:`K_SCALE`)
    of every identified valve; the normal equations are assembled block by block from
    the per-valve regressors (the design matrix is never formed).
    """

    def __init__(self, st: Stacked, rig: Rig, weights: tuple[float, float]) -> None:
        self.st, self.rig = st, rig
        self.rows = np.flatnonzero(st.mask)  # usable rows (before the beyond-top rule)
        self.weights = weights
        self.beta0 = rig.fluid.beta

    def assemble(self, dbs: Sequence[float], free: FreeSet) -> _Normal:
        """Normal equations for deadbands ``dbs`` and the free set ``free``."""
        st, rig = self.st, self.rig
        rows = self.rows[~beyond_identified(st.x[:, self.rows], dbs, free, rig)]
        w = np.array(self.weights)
        y = st.y[:, rows].copy()
        cb = st.c_beta[:, rows] / self.beta0
        R: dict[int, np.ndarray] = {}
        blocks = []
        col = 1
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
        G[0, 0] = float(sum(w2[e] * cb[e] @ cb[e] for e in range(2)))
        h[0] = float(sum(w2[e] * cb[e] @ y[e] for e in range(2)))
        for i, ci, TLi in blocks:
            si = np.array(VALVE_SIGNS[i])
            sl_i = slice(ci, ci + TLi.shape[1])
            comb = sum(w2[e] * si[e] * cb[e] for e in range(2))
            G[0, sl_i] = R[i] @ comb
            G[sl_i, 0] = G[0, sl_i]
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
        return _Normal(G=G, h=h, bb=bb, blocks=tuple(blocks), n_rows=2 * rows.size,
                       R=R, y=y, rows=rows)

    def predict(self, nm: _Normal, sol: np.ndarray) -> np.ndarray:
        """Predicted left-hand sides (2, m) (unweighted, fixed valves removed)."""
        cb = self.st.c_beta[:, nm.rows] / self.beta0
        out = cb * sol[0]
        for i, c, TL in nm.blocks:
            flow = sol[c:c + TL.shape[1]] @ nm.R[i]
            out = out + np.array(VALVE_SIGNS[i])[:, None] * flow
        return out


def _nnls_normal(G: np.ndarray, h: np.ndarray, bb: float) -> tuple[np.ndarray, float]:
    """min ||A x - b||^2, x >= 0, from G = A^T A, h = A^T b, bb = b^T b; returns x and
    the residual sum of squares."""
    scale = np.sqrt(np.maximum(np.diag(G), 1e-300))
    Gs = G / np.outer(scale, scale)
    hs = h / scale
    R = np.linalg.cholesky(Gs + 1e-12 * np.eye(len(hs))).T
    z, _ = nnls(R, np.linalg.solve(R.T, hs), maxiter=50 * len(hs))
    sol = z / scale
    ss = float(bb - 2.0 * sol @ h + sol @ G @ sol)
    return sol, max(ss, 0.0)


def _unpack(sol: np.ndarray, blocks, rig: Rig, beta0: float):
    beta = beta0 / max(sol[0], 1e-12)
    K = [np.asarray(v.K, dtype=float) for v in rig.valves]
    for i, col, TL in blocks:
        n = TL.shape[1]
        K[i] = TL @ (sol[col:col + n] * K_SCALE)
    return beta, K


def _nrmse_fit(y: np.ndarray, yhat: np.ndarray) -> float:
    den = np.linalg.norm(y - y.mean())
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den)) if den > 0 else float("nan")


def _search_deadband(prob: _Problem, i: int, dbs: list[float], free: FreeSet,
                     sol: np.ndarray, blocks, center: float, half: float) -> float:
    """Best deadband of valve ``i`` with every other parameter fixed at ``sol``."""
    st, rig = prob.st, prob.rig
    valve = rig.valves[i]
    grid = tuple(valve.opening_grid)
    beta, K = _unpack(sol, blocks, rig, prob.beta0)
    w = np.array(prob.weights)
    sg = np.array(VALVE_SIGNS[i])
    lo_db = max(valve.v_min, center - half - DB_COARSE)
    hi_db = min(valve.v_max - grid[1], center + half + DB_COARSE)
    # The same rows for every candidate: beyond-top samples of valve i for the lowest.
    rows = prob.rows[::DB_STRIDE]
    out = beyond_identified(st.x[:, rows], dbs, free, rig, skip=i)
    out |= st.x[i, rows] > lo_db + top_opening(grid, free.knots[i])
    rows = rows[~out]
    # Rows where valve i can be open for some candidate, and the padded support.
    h_w = st.window // 2
    near = _dilate(st.x[i] > lo_db, h_w)
    ext = np.flatnonzero(_dilate(near, h_w))
    sel_rows = rows[near[rows]]
    pos = np.searchsorted(ext, sel_rows)
    # Residual of everything except valve i on those rows, weighted and combined.
    r = st.y[:, sel_rows] - st.c_beta[:, sel_rows] / beta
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
    x_ext, rs_ext = st.x[i, ext], st.rs[i, ext]

    def score(db: float) -> float:
        W = np.vstack(table_basis(x_ext - db, grid)) * rs_ext
        B = convolve1d(W, st.kernel, axis=1, mode="constant")[:, pos]
        Rm = (TL[1:].T @ B) * K_SCALE
        z, ss = _nnls_normal(g2 * (Rm @ Rm.T), Rm @ comb, rr)
        if not valid_start(TL @ z, grid):
            return np.inf
        return ss

    def best(cands: np.ndarray, keep: float) -> float:
        cands = cands[(cands >= lo_db) & (cands <= hi_db)]
        scores = np.array([score(float(c)) for c in cands])
        if not cands.size or not np.isfinite(scores).any():
            return keep
        return float(cands[int(np.argmin(scores))])

    db = best(np.arange(center - half, center + half + 1e-9, DB_COARSE), center)
    return best(np.arange(db - DB_COARSE, db + DB_COARSE + 1e-9, DB_FINE), db)


def valid_start(K: np.ndarray, grid: Sequence[float]) -> bool:
    """True if the table rises from its first knot on (see :data:`FIRST_SEGMENT_MIN`)."""
    for j in range(1, len(K) - 1):
        if grid[j + 1] > START_CHECK_V:
            break
        if K[j] < FIRST_SEGMENT_MIN * K[j + 1]:
            return False
    return True


def _free_from_counts(counts: list[np.ndarray], valves: Sequence[bool], dt: float
                      ) -> FreeSet:
    n_min = KNOT_SECONDS_MIN / dt
    knots = tuple(tuple(bool(j > 0 and c[j] >= n_min and valves[i]) for j in range(len(c)))
                  for i, c in enumerate(counts))
    return FreeSet(valves=tuple(bool(v and any(k)) for v, k in zip(valves, knots,
                                                                   strict=True)),
                   knots=knots)


def _stderr(nm: _Normal, sol: np.ndarray, ss: float, rig: Rig, beta0: float
            ) -> tuple[float, list[np.ndarray]]:
    """Standard errors of beta and of every knot from sigma^2 (A^T A)^-1."""
    dof = max(1, nm.n_rows - len(sol))
    cov = ss / dof * np.linalg.pinv(nm.G)
    u = max(sol[0], 1e-12)
    beta_se = float(beta0 / u**2 * np.sqrt(cov[0, 0]))
    ses = [np.zeros(len(v.K)) for v in rig.valves]
    for i, col, TL in nm.blocks:
        n = TL.shape[1]
        C = cov[col:col + n, col:col + n] * K_SCALE**2
        ses[i] = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", TL, C, TL), 0.0))
    return beta_se, ses


def _counts(st: Stacked, rig: Rig, dbs: Sequence[float]) -> list[np.ndarray]:
    return [knot_samples(st, i, v.opening_grid, dbs[i], rig.dPt, v.v_max)
            for i, v in enumerate(rig.valves)]


def equation_error(st: Stacked, rig: Rig, progress=None) -> Stage1Result:
    """Run stage 1 on stacked logs (see module docstring)."""
    dt = st.dt
    # Valves: opened beyond the nominal deadband at a real pressure drop, long enough?
    valves = []
    for i, v in enumerate(rig.valves):
        opened = st.mask & (st.x[i] > v.deadband + 0.3) & (np.abs(st.dp[i]) >
                                                            DP_MIN_FACTOR * rig.dPt)
        valves.append(bool(opened.sum() * dt >= VALVE_SECONDS_MIN))
    nominal = [float(v.deadband) for v in rig.valves]
    dbs = list(nominal)
    free = _free_from_counts(_counts(st, rig, dbs), valves, dt)
    prob = _Problem(st, rig, (1.0, 1.0))
    nm = prob.assemble(dbs, free)
    sol, _ = _nnls_normal(nm.G, nm.h, nm.bb)
    # Equation weights from the residual spread of each equation.
    res = nm.y - prob.predict(nm, sol)
    sd = np.maximum(res.std(axis=1), 1e-12)
    prob.weights = (float(1.0 / sd[0]), float(1.0 / sd[1]))
    nm = prob.assemble(dbs, free)
    sol, _ = _nnls_normal(nm.G, nm.h, nm.bb)
    for sweep in range(DB_SWEEPS):
        half = DB_RANGE
        for i in range(5):
            if free.n_free(i) == 0:
                continue
            center = nominal[i]
            dbs[i] = _search_deadband(prob, i, dbs, free, sol, nm.blocks, center, half)
        # Excitation with the new deadbands, then a joint refit.
        free = _free_from_counts(_counts(st, rig, dbs), free.valves, dt)
        nm = prob.assemble(dbs, free)
        sol, _ = _nnls_normal(nm.G, nm.h, nm.bb)
        if progress is not None:
            progress(f"deadband sweep {sweep + 1}/{DB_SWEEPS}")
    # A deadband is identified only with data just above it (its first knot informed);
    # otherwise the nominal one is kept.
    counts = _counts(st, rig, dbs)
    n_min = KNOT_SECONDS_MIN / dt
    db_ident = [bool(free.n_free(i) > 0 and counts[i][1] >= n_min) for i in range(5)]
    for i in range(5):
        if not db_ident[i]:
            dbs[i] = nominal[i]
    counts = _counts(st, rig, dbs)
    free = _free_from_counts(counts, free.valves, dt)
    # Standard-error test. The filtered residuals are correlated over the filter
    # window: the standard errors of white-noise theory are too small by ~sqrt(window).
    inflate = math.sqrt(st.window)
    for _ in range(3):
        nm = prob.assemble(dbs, free)
        sol, ss = _nnls_normal(nm.G, nm.h, nm.bb)
        beta, K = _unpack(sol, nm.blocks, rig, prob.beta0)
        beta_se, ses = _stderr(nm, sol, ss, rig, prob.beta0)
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
    for i in range(5):
        if free.n_free(i) == 0:
            dbs[i] = nominal[i]
            db_ident[i] = False
            K[i] = np.asarray(rig.valves[i].K, dtype=float)
            ses[i] = np.zeros(len(K[i]))
    yhat = prob.predict(nm, sol)
    fit = (_nrmse_fit(nm.y[0], yhat[0]), _nrmse_fit(nm.y[1], yhat[1]))
    return Stage1Result(
        beta=float(beta), beta_stderr=beta_se, deadbands=tuple(float(d) for d in dbs),
        K=tuple(tuple(float(k) for k in Ki) for Ki in K),
        K_stderr=tuple(tuple(float(s) for s in si) for si in ses), free=free,
        knot_samples=tuple(tuple(int(c) for c in ci) for ci in counts),
        weights=prob.weights, fit=fit, deadband_identified=tuple(db_ident))

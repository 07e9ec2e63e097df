"""Shooting windows and the parametrisation of the output-error stage.

Windows: the usable stretches of the identification logs (between cavitation episodes,
:func:`stretches`) are cut into windows of at most ``window_max_s`` s and these into
shooting intervals of ``interval_s`` s (:func:`shooting_windows`; settings:
:class:`~pvtool.identify.settings.OutputErrorSettings`). Each window is a free-run
simulation from estimated initial pressures; the windows limit how far an error of the
tables near the deadbands (where a real valve's curve is not piecewise linear) can drift
a closed chamber's pressure.

Parameters: ``p = p0 + M theta`` (:class:`Parametrisation`, :func:`parametrise`) with
``theta`` the free parameters: beta relative to stage 1 (bounds 0.5..2), alpha0 (the
entrained air, units of :data:`~pvtool.identify.estimation.continuity.AIR_SCALE`, 0 to
``air_max``), the identified deadbands (within ``db_bound`` V of stage 1) and the
non-negative knot increments of each identified valve (monotone non-negative tables, at
most ``k_max_factor`` times the largest nominal gain). Their kinds are in
:attr:`Parametrisation.kind`.

Parameters that the output error hardly determines (:func:`determined`: a knot increment
or alpha0 whose standard error at the start, scaled by the square root of the interval
length for the correlated residuals, exceeds ``freeze_rel`` of its value; a deadband
beyond ``freeze_db`` V) keep their stage-1 values (:func:`freeze`): e.g. the upper knots
of a valve that is wide open only when both chambers are connected, where the pressures
barely depend on its gain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.optimize import lsq_linear

from pvtool.identify.estimation.continuity import AIR_SCALE
from pvtool.identify.estimation.equation_error import Stage1Result
from pvtool.identify.estimation.knots import (
    K_SCALE,
    beyond_identified,
    fill_table,
    increment_map,
    knot_map,
)
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.estimation.pressure_model import Layout, model_inputs
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.settings import OutputErrorSettings
from pvtool.model.params import Rig

#: Kinds of free parameters (:attr:`Parametrisation.kind`): beta (relative to stage 1),
#: a deadband (V), a knot increment (units of
#: :data:`~pvtool.identify.estimation.knots.K_SCALE`), alpha0 (units of
#: :data:`~pvtool.identify.estimation.continuity.AIR_SCALE`).
BETA, DEADBAND, KNOT_INCREMENT, AIR = 0, 1, 2, 3


def stretches(mask: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """Runs ``[a, b)`` of True in ``mask`` at least ``min_len`` samples long."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True) if b - a >= min_len]


@dataclass(frozen=True, eq=False)
class Window:
    """One stretch cut into K intervals of L samples: the inputs ``U`` (N_IN, K L) and the
    measured pressures ``Y`` (2, K L + 1; Pa) at the samples and the end."""

    U: np.ndarray
    Y: np.ndarray
    K: int


def shooting_windows(preps: Sequence[Prepared], L: int, rig: Rig, s1: Stage1Result,
                     window_max_s: float) -> list[Window]:
    """The shooting windows of the identification logs.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs.
    L : int
        Samples per shooting interval.
    rig : Rig
        The nominal rig (opening grids).
    s1 : Stage1Result
        The equation-error result: as in stage 1, no sample with a valve open beyond its
        highest identified knot is used.
    window_max_s : float
        Longest window, s.

    Returns
    -------
    list of Window
        The windows, log by log and in time order (inputs, pressures in Pa).
    """
    out = []
    for prep in preps:
        U_all = model_inputs(prep)
        Y_all = np.vstack([prep.P1, prep.P2])
        k_max = max(1, int(round(window_max_s / (L * prep.dt))))
        usable = prep.mask & ~beyond_identified(prep.x, s1.params.deadbands, s1.free, rig)
        for a0, b in stretches(usable, L + 1):
            for a in range(a0, b - L, k_max * L):
                K = min(k_max, (b - 1 - a) // L)
                if K < 1:
                    continue
                e = a + K * L
                out.append(Window(U=U_all[:, a:e], Y=Y_all[:, a:e + 1], K=K))
    return out


@dataclass(frozen=True)
class Parametrisation:
    """``p = p0 + M theta`` with bounds ``lb <= theta <= ub`` (see module docstring).

    ``theta0``: the start (stage 1); per free parameter ``c``: ``kind[c]`` (:data:`BETA`,
    :data:`DEADBAND`, :data:`KNOT_INCREMENT` or :data:`AIR`) and ``valve[c]`` (0..4, -1
    for beta and alpha0).
    """

    p0: np.ndarray
    M: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    theta0: np.ndarray
    kind: np.ndarray
    valve: np.ndarray


class _Columns:
    """The free parameters of a :class:`Parametrisation` as they are added."""

    def __init__(self) -> None:
        self.cols: list[np.ndarray] = []
        self.lb: list[float] = []
        self.ub: list[float] = []
        self.th0: list[float] = []
        self.kind: list[int] = []
        self.valve: list[int] = []

    def add(self, col: np.ndarray, bounds: tuple[float, float], th0: float, kind: int,
            valve: int) -> None:
        self.cols.append(col)
        self.lb.append(bounds[0])
        self.ub.append(bounds[1])
        self.th0.append(th0)
        self.kind.append(kind)
        self.valve.append(valve)

    def parametrisation(self, p0: np.ndarray) -> Parametrisation:
        lb, ub = np.array(self.lb), np.array(self.ub)
        return Parametrisation(p0=p0, M=np.column_stack(self.cols), lb=lb, ub=ub,
                               theta0=np.clip(np.array(self.th0), lb, ub),
                               kind=np.array(self.kind, dtype=int),
                               valve=np.array(self.valve, dtype=int))


def parametrise(rig: Rig, layout: Layout, s1: Stage1Result, settings: OutputErrorSettings
                ) -> Parametrisation:
    """Free parameters of stage 2 from the stage-1 result and its free set.

    Parameters
    ----------
    rig : Rig
        The nominal rig (valves kept nominal where stage 1 identified nothing).
    layout : Layout
        The order of the parameter vector ``p``.
    s1 : Stage1Result
        The equation-error result: the start and the free set.
    settings : OutputErrorSettings
        The bounds (``db_bound``, ``k_max_factor``, ``air_max``).

    Returns
    -------
    Parametrisation
        ``p0``, ``M`` (Pa, V, m^3/s/sqrt(Pa) per unit of ``theta``), bounds and start.
    """
    free, start = s1.free, s1.params
    dbs0 = list(start.deadbands)
    K0 = [np.zeros(len(g)) for g in layout.grids]
    out = _Columns()
    out.add(layout.direction(beta=start.beta), (0.5, 2.0), 1.0, BETA, -1)
    out.add(layout.direction(alpha0=AIR_SCALE), (0.0, settings.air_max / AIR_SCALE),
            start.alpha0 / AIR_SCALE, AIR, -1)
    for i, v in enumerate(rig.valves):
        if free.n_free(i) == 0:
            dbs0[i], K0[i] = v.deadband, np.asarray(v.K, dtype=float)
        elif s1.deadband_identified[i]:
            db = start.deadbands[i]
            dbs0[i] = 0.0
            lo = max(v.v_min, db - settings.db_bound)
            hi = min(v.v_max - v.opening_grid[1], db + settings.db_bound)
            out.add(layout.direction(deadbands={i: 1.0}), (lo, hi), db, DEADBAND, i)
    k_max = settings.k_max_factor * max(max(v.K) for v in rig.valves) / K_SCALE
    for i, v in enumerate(rig.valves):
        if free.n_free(i) == 0:
            continue
        TL = knot_map(v.opening_grid, free.knots[i], flat_above=False) @ increment_map(
            free.n_free(i))
        # Knots above the highest identified one: their model values, held fixed.
        above = ~np.any(TL != 0.0, axis=1)
        above[0] = False
        filled = np.asarray(fill_table(v, np.asarray(start.K[i]), free.knots[i], True))
        K0[i] = np.where(above, filled, 0.0)
        kf = np.asarray(start.K[i], dtype=float)[[j for j, f in enumerate(free.knots[i]) if f]]
        d0 = np.diff(np.concatenate([[0.0], kf])) / K_SCALE
        for c in range(TL.shape[1]):
            out.add(layout.direction(knots={i: TL[:, c] * K_SCALE}), (0.0, k_max),
                    max(float(d0[c]), 0.0), KNOT_INCREMENT, i)
    p0 = layout.vector(ParameterSet(beta=0.0, alpha0=0.0, deadbands=tuple(dbs0),
                                    K=tuple(K0)))
    return out.parametrisation(p0)


def determined(H: np.ndarray, rss: float, n_res: int, theta: np.ndarray,
               par: Parametrisation, L: int, settings: OutputErrorSettings) -> np.ndarray:
    """Which free parameters the output error determines (``freeze_rel``, ``freeze_db``
    of ``settings``; module docstring).

    Parameters
    ----------
    H : numpy.ndarray
        Gauss-Newton matrix of the (scaled) residuals in ``theta``.
    rss : float
        Residual sum of squares (scaled).
    n_res : int
        Number of residuals.
    theta : numpy.ndarray
        The free parameters (units of :attr:`Parametrisation.kind`).
    par : Parametrisation
        Their kinds.
    L : int
        Samples per shooting interval.
    settings : OutputErrorSettings
        The freezing rule's thresholds.

    Returns
    -------
    numpy.ndarray of bool
        True for the parameters to keep free.
    """
    d = np.diag(H)
    informed = d > 1e-12 * d.max()  # a parameter without data has no curvature at all
    cov = np.zeros_like(H)
    sub = np.ix_(informed, informed)
    cov[sub] = rss / max(1, n_res - theta.size) * np.linalg.pinv(H[sub])
    se = np.where(informed, np.sqrt(np.maximum(np.diag(cov), 0.0)) * math.sqrt(L), np.inf)
    keep = np.ones(theta.size, dtype=bool)
    db = par.kind == DEADBAND
    keep[db] = se[db] <= settings.freeze_db
    rel = (par.kind == KNOT_INCREMENT) | (par.kind == AIR)
    keep[rel] = se[rel] <= settings.freeze_rel * np.maximum(np.abs(theta[rel]), 1e-3)
    return keep


def freeze(par: Parametrisation, theta: np.ndarray, keep: np.ndarray
           ) -> tuple[Parametrisation, np.ndarray]:
    """Fix the parameters not in ``keep`` at their values.

    Parameters
    ----------
    par : Parametrisation
        The parametrisation.
    theta : numpy.ndarray
        The current free parameters (units of :attr:`Parametrisation.kind`).
    keep : numpy.ndarray of bool
        The parameters that stay free.

    Returns
    -------
    Parametrisation
        The same ``p`` with only the kept parameters free.
    numpy.ndarray
        Their values.
    """
    drop = ~keep
    p0 = par.p0 + par.M[:, drop] @ theta[drop]
    new = Parametrisation(p0=p0, M=par.M[:, keep], lb=par.lb[keep], ub=par.ub[keep],
                          theta0=theta[keep], kind=par.kind[keep], valve=par.valve[keep])
    return new, theta[keep]


def bounded_step(H: np.ndarray, g: np.ndarray, lam: float, theta: np.ndarray,
                 lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """argmin 0.5 d^T (H + lam diag H) d + g^T d with lb <= theta + d <= ub (an
    indefinite ``H``, from a condensation's cancellation, with its eigenvalues clipped
    to small positive ones)."""
    dg = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
    scale = 1.0 / np.sqrt(dg)
    Hs = H * np.outer(scale, scale) + lam * np.eye(len(g))
    gs = g * scale
    try:
        c = cho_factor(Hs + 1e-12 * np.eye(len(g)))
        R = np.triu(c[0]) if not c[1] else np.triu(c[0].T)
        rhs = -cho_solve(c, gs)
    except LinAlgError:  # the condensed matrix lost its definiteness to cancellation
        w, V = np.linalg.eigh(0.5 * (Hs + Hs.T))
        w = np.maximum(w, 1e-12 * max(float(w.max()), 1.0))
        R = np.sqrt(w)[:, None] * V.T
        rhs = -(V @ ((V.T @ gs) / w))
    lo = (lb - theta) / scale
    hi = (ub - theta) / scale
    lo = np.minimum(lo, 0.0)
    hi = np.maximum(hi, 0.0)
    res = lsq_linear(R, R @ rhs, bounds=(lo, hi), method="bvls")
    return res.x * scale

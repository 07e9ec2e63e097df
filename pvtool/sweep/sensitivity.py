"""First-order and total Sobol indices of a ``sobol`` sweep, with bootstrap intervals.

For each scenario and controller, the metrics of :data:`SOBOL_METRICS` on Saltelli's
sets (A, B, AB_i of :mod:`pvtool.sweep.design`) go to :func:`scipy.stats.sobol_indices`
as its precomputed ``f_A``, ``f_B``, ``f_AB`` (Saltelli 2010 estimators, the ``samples``
base points a power of 2, as scipy requires for the balance of Sobol' points). The 95 %
intervals are percentile bootstraps over the base points (:func:`scipy.stats.bootstrap`
with the sweep's seed, so a rerun gives the same intervals; percentile rather than
scipy's BCa because BCa's jackknife would need ``n - 1`` points, not a power of 2). A
group with a failed run has no indices (NaN, ``failed`` > 0).

``sensitivity.csv`` has one row per scenario, controller, metric and parameter: columns
``scenario``, ``trajectory``, ``controller``, ``supply``, ``metric``, ``parameter``,
``S1``, ``S1_low``, ``S1_high``, ``ST``, ``ST_low``, ``ST_high``, ``n`` (base points)
and ``failed`` (failed runs of the group).
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from pvtool.sweep.results import SweepTable
from pvtool.sweep.spec import SweepSpec

#: Metrics whose indices are computed: max |z1|, final |z1| (rad), supply energy (J).
SOBOL_METRICS = ("max_abs_z1", "final_abs_z1", "E_supply")
SENSITIVITY_CSV = "sensitivity.csv"
SENSITIVITY_JSON = "sensitivity.json"


def _indices(f_A: np.ndarray, f_B: np.ndarray, f_AB: np.ndarray) -> np.ndarray:
    """``[S1..., ST...]`` from scipy's estimator on precomputed outputs."""
    n = f_A.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.sobol_indices(func={"f_A": f_A[None, :], "f_B": f_B[None, :],
                                        "f_AB": f_AB[:, None, :]}, n=n)
    return np.concatenate([np.atleast_1d(res.first_order), np.atleast_1d(res.total_order)])


def group_indices(f: np.ndarray, d: int, seed: int,
                  n_resamples: int = 999) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices and their 95 % bootstrap bounds for one metric: ``f`` has shape
    ``(d + 2, n)`` (blocks A, B, AB_1..AB_d). Returns ``(est, low, high)``, each
    ``[S1_1..S1_d, ST_1..ST_d]``."""
    f_A, f_B, f_AB = f[0], f[1], f[2:]
    est = _indices(f_A, f_B, f_AB)
    n = f.shape[1]

    def statistic(idx: np.ndarray) -> np.ndarray:
        idx = idx.astype(int)
        return _indices(f_A[idx], f_B[idx], f_AB[:, idx])

    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        boot = stats.bootstrap((np.arange(n),), statistic, vectorized=False,
                               n_resamples=n_resamples, method="percentile",
                               confidence_level=0.95, rng=np.random.default_rng(seed))
    ci = boot.confidence_interval
    return est, np.asarray(ci.low), np.asarray(ci.high)


def sobol_table(table: SweepTable, spec: SweepSpec) -> pd.DataFrame:
    """The indices of every scenario, controller, metric and sampled parameter (module
    docstring) of a ``sobol`` sweep's results (``spec.bootstrap`` resamples)."""
    names = [p.name for p in spec.sampled]
    d, n = len(names), spec.samples
    recs = []
    for (si, ctrl), g in table.frame.groupby(["scenario", "controller"], sort=False):
        g = g.sort_values(["block", "point"])
        n_failed = int((g["status"] != "ok").sum())
        sc = spec.scenarios[int(si)]
        for metric in SOBOL_METRICS:
            f = g[metric].to_numpy(dtype=float).reshape(d + 2, n)
            if n_failed or not np.isfinite(f).all():
                est = low = high = np.full(2 * d, np.nan)
            else:
                est, low, high = group_indices(f, d, spec.seed, spec.bootstrap)
            for j, name in enumerate(names):
                recs.append({"scenario": int(si), "trajectory": sc.trajectory.name,
                             "controller": ctrl, "supply": g["supply"].iloc[0], "metric": metric,
                             "parameter": name, "S1": est[j], "S1_low": low[j],
                             "S1_high": high[j], "ST": est[d + j], "ST_low": low[d + j],
                             "ST_high": high[d + j], "n": n, "failed": n_failed})
    return pd.DataFrame.from_records(recs)

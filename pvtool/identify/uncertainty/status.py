"""The status of each identified quantity: what its standard error means.

Stage 2's free parameters at its optimum are ``estimated``, ``at bound`` (pinned at a
bound of the parametrisation: the standard error says nothing then) or ``not
determined`` (in the null space of the information matrix) (:func:`parameter_status`).
The values stage 2 keeps from stage 1 and the deadbands stage 1 left nominal are ``from
stage 1`` / ``nominal`` where the two-step covariance gives them a variance
(:func:`prior_status`), else ``not determined``. The statuses are those of
:mod:`pvtool.identify.parameters`; each is per entry of the pressure model's vector
``p``, which :meth:`~pvtool.identify.estimation.pressure_model.Layout.named` names.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pvtool.identify.estimation.shooting import Parametrisation
from pvtool.identify.parameters import (
    AT_BOUND,
    ESTIMATED,
    FROM_STAGE1,
    NOMINAL,
    NOT_DETERMINED,
)


def owners(M: np.ndarray) -> np.ndarray:
    """Per column of ``M``: the entry of ``p`` it sets (the first of its largest
    entries; for a knot increment, its own knot)."""
    col = np.abs(M)
    return np.array([int(np.flatnonzero(col[:, c] >= (1.0 - 1e-12) * col[:, c].max())[0])
                     for c in range(M.shape[1])], dtype=int)


def at_bounds(par: Parametrisation, theta: np.ndarray) -> np.ndarray:
    """Which free parameters ``theta`` of ``par`` sit at a bound (within 1e-9 of the
    range)."""
    span = np.maximum(par.ub - par.lb, 1e-300)
    return (np.abs(theta - par.lb) <= 1e-9 * span) | (np.abs(par.ub - theta) <= 1e-9 * span)


def parameter_status(par: Parametrisation, theta: np.ndarray, H: np.ndarray) -> list[str]:
    """Status (:data:`ESTIMATED`, :data:`AT_BOUND`, :data:`NOT_DETERMINED`) of each entry
    of ``p``.

    Parameters
    ----------
    par : Parametrisation
        The final parametrisation (frozen parameters are not in it).
    theta : numpy.ndarray
        The final free parameters.
    H : numpy.ndarray
        Gauss-Newton (information) matrix in ``theta``.

    Returns
    -------
    list of str
        Per entry of ``p``: the status of the free parameter that sets it (for a knot, its
        own increment); entries no free parameter sets are :data:`NOT_DETERMINED`.
    """
    status = [NOT_DETERMINED] * par.M.shape[0]
    if theta.size == 0:
        return status
    at_bound = at_bounds(par, theta)
    w, V = np.linalg.eigh(0.5 * (H + H.T))
    null = w <= 1e-12 * max(float(w.max()), 0.0) if w.size else np.zeros(0, dtype=bool)
    singular = np.any(np.abs(V[:, null]) > 1e-6, axis=1) if null.any() \
        else np.zeros(theta.size, dtype=bool)
    for c, owner in enumerate(owners(par.M)):
        status[owner] = AT_BOUND if at_bound[c] else NOT_DETERMINED if singular[c] \
            else ESTIMATED
    return status


def prior_status(status: Sequence[str], M: np.ndarray, keep: np.ndarray, var: np.ndarray,
                 n_nominal: int) -> list[str]:
    """The statuses of ``p`` with the values stage 2 keeps from stage 1 that have a
    variance marked so.

    Parameters
    ----------
    status : sequence of str
        Per entry of ``p``: :func:`~pvtool.identify.uncertainty.status.parameter_status` of the
        final (free) parameters.
    M : numpy.ndarray
        Columns of ``p`` of all parameters, free and frozen, the last ``n_nominal`` the
        :func:`~pvtool.identify.uncertainty.stage1.nominal_deadbands`.
    keep : numpy.ndarray of bool
        The free parameters (the columns of ``M``).
    var : numpy.ndarray
        Variance of each parameter (the diagonal of the covariance of
        :func:`~pvtool.identify.uncertainty.twostep.two_step`).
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

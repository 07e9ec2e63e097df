"""The two-step covariance: stage 1's uncertainty in stage 2's intervals.

Stage 2's free parameters ``theta2`` solve ``g2(theta2; theta1) = 0`` with ``theta1``
the values it keeps from stage 1, so (Murphy & Topel 1985; Newey & McFadden 1994,
sec. 6) ``d theta2 / d theta1 = -H22^-1 H21`` (``H21`` the condensed Gauss-Newton
coupling of the free and frozen parameters) and the covariance of ``theta2`` gains
``(H22^-1 H21) V1 (H22^-1 H21)^T`` (:func:`two_step`), ``V1`` stage 1's covariance of the
frozen values (:mod:`~pvtool.identify.uncertainty.stage1`). The frozen parameters keep
``V1`` (their stage-1 uncertainty) instead of zero, and the knots a frozen increment or
deadband moves (the interpolated knots below and between the identified ones, the whole
table shifted by its deadband) get theirs through ``p = p0 + M theta``.
"""

from __future__ import annotations

import numpy as np


def held_solve(H: np.ndarray, rhs: np.ndarray, held: np.ndarray) -> np.ndarray:
    """``H^-1 rhs`` with the parameters ``held`` (at a bound of their fit) fixed: their
    rows are 0 and the others solve the system without them (pseudo-inverse)."""
    out = np.zeros((H.shape[0], rhs.shape[1]))
    free = ~held
    out[free] = np.linalg.pinv(H[np.ix_(free, free)]) @ rhs[free]
    return out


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
        Stage 1's covariance of all parameters
        (:func:`~pvtool.identify.uncertainty.stage1.frozen_covariance`).
    active : numpy.ndarray of bool, optional
        Of the free parameters (``keep``'s order), those at a bound of stage 2's fit
        (:func:`~pvtool.identify.uncertainty.status.at_bounds`): a frozen value moved by
        a little leaves them there, so their rows of ``A`` are 0 and the others' ``A`` is
        that of the free parameters off their bounds (as
        :func:`~pvtool.identify.uncertainty.stage1.bounded_response` for stage 1).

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
    A = held_solve(H[np.ix_(keep, keep)], H[np.ix_(keep, fr)], held)
    V11 = V1[np.ix_(fr, fr)]
    out = np.zeros_like(H)
    out[np.ix_(keep, keep)] = cov2 + A @ V11 @ A.T
    out[np.ix_(keep, fr)] = -A @ V11
    out[np.ix_(fr, keep)] = (-A @ V11).T
    out[np.ix_(fr, fr)] = V11
    return out, -A

"""Stage 2's robust covariance: a sandwich whose meat is a Newey-West sum of scores.

The residuals of stage 2 are far from white (their autocorrelation is about 0.95 at
10 ms: sensor noise is white, but model error and the free-run drift within a shooting
window are not), so ``sigma^2 (J^T J)^-1`` (:func:`white_covariance`, kept for
comparison) understates the uncertainty many times over. The covariance is a sandwich
``N/(N-n) H^-1 meat H^-1`` (:func:`robust_covariance`; ``H`` the condensed Gauss-Newton
matrix, ``n`` free parameters) whose meat is a Newey-West (Bartlett kernel) sum over the
profiled scores of the ``N`` shooting intervals
(:class:`~pvtool.identify.estimation.output_error.Information`), with a bandwidth of
``hac_s`` s (:class:`~pvtool.identify.settings.UncertaintySettings`) inside each window
and none across windows (:func:`bartlett_meat` per window): each window is its own free
run from estimated initial pressures, and the validation's residual autocorrelation has
decayed by 0.25 s. A cluster sandwich over blocks of windows would be of rank at most
G - 1 for G blocks, too few for the parameters.
"""

from __future__ import annotations

import numpy as np

from pvtool.identify.estimation.output_error import Information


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


def robust_covariance(info: Information, M: np.ndarray, interval_s: float, hac_s: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Covariance of the free parameters, then of ``p = p0 + M theta``: the sandwich of
    the module docstring from the :class:`Information` of the free parameters at the
    optimum, the Bartlett bandwidth ``hac_s`` s over intervals of ``interval_s`` s."""
    n_int = sum(s.shape[0] for s in info.scores)
    bandwidth = int(round(hac_s / interval_s))
    meat = sum(bartlett_meat(s, bandwidth) for s in info.scores) \
        * (n_int / max(1, n_int - info.H.shape[0]))
    Hinv = np.linalg.pinv(info.H)
    cov_th = Hinv @ meat @ Hinv
    return cov_th, M @ cov_th @ M.T


def white_covariance(H: np.ndarray, M: np.ndarray, rss: float, dof: int) -> np.ndarray:
    """Covariance of ``p`` if the residuals were white, ``sigma^2 H^-1`` with ``sigma^2 =
    rss / dof`` (for comparison)."""
    return M @ (rss / dof * np.linalg.pinv(H)) @ M.T

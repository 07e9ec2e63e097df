"""The fit figure of identification and validation: NRMSE fit in percent."""

from __future__ import annotations

import numpy as np


def nrmse_fit(y: np.ndarray, yhat: np.ndarray) -> float:
    """NRMSE fit, ``100 (1 - ||y - yhat|| / ||y - mean y||)``.

    Parameters
    ----------
    y : numpy.ndarray
        Measured series (any unit).
    yhat : numpy.ndarray
        Predicted or simulated series, same shape and unit as ``y``.

    Returns
    -------
    float
        The fit, %: 100 for a perfect prediction, 0 for the mean of ``y``; NaN when ``y``
        is constant.
    """
    den = float(np.linalg.norm(y - np.mean(y)))
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den)) if den > 0 else float("nan")

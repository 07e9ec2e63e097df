"""Divergence guard: stop a run on NaN/Inf or a pressure outside [-1.01325 bar (absolute
vacuum), 100 MPa], and refuse a finished run with a non-finite column
(:func:`check_columns`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pvtool.errors import NumericalError

P_MIN = -101325.0  #: Pa, lowest possible gauge pressure (absolute vacuum, 1 standard atm)
P_MAX = 1.0e8  #: Pa, highest plausible pressure


def check_states(X: np.ndarray, t: np.ndarray, names: Sequence[str]) -> None:
    """Raise ``NumericalError`` naming the time and the state of the first violation.

    Parameters
    ----------
    X : array (n_states or more rows, n_times); the first rows are the named states
    t : times (s) of the columns
    names : state names of the first rows
    """
    n = len(names)
    Xs = X[:n]
    i1, i2 = names.index("P1"), names.index("P2")
    # the common case at once: no NaN or Inf (a sum of finite states is finite; an
    # overflowing one is looked at row by row below) and both pressures in range. A
    # contiguous X (a chunk of the engine's log) is summed whole, in one pass: the rows
    # below the states only send a non-finite sum to the row-by-row check.
    P = Xs[[i1, i2]]
    with np.errstate(over="ignore", invalid="ignore"):
        total = (X if X.flags.forc else Xs).sum()
    if np.isfinite(total) and P.min() >= P_MIN and P.max() <= P_MAX:
        return
    bad = ~np.isfinite(Xs)
    for i in (i1, i2):
        with np.errstate(invalid="ignore"):
            bad[i] |= (Xs[i] < P_MIN) | (Xs[i] > P_MAX)
    if not bad.any():
        return
    col = int(np.argmax(bad.any(axis=0)))
    row = int(np.argmax(bad[:, col]))
    name, value = names[row], Xs[row, col]
    if name in ("P1", "P2") and np.isfinite(value):
        what = f"{name} = {value:.12g} Pa outside [{P_MIN:.0f}, {P_MAX:.0f}] Pa"
    else:
        what = f"{name} = {value}"
    raise NumericalError(f"simulation diverged at t = {t[col]:.4f} s: {what}")


def check_columns(cols: Mapping[str, np.ndarray]) -> None:
    """Raise ``NumericalError`` naming the time and the column of the first non-finite
    value of a run's numeric columns (``cols["t"]`` the times): finite states can still
    give an infinite power or energy (an overflow), which is no result either."""
    t = cols["t"]
    first: tuple[int, str, float] | None = None
    for name, v in cols.items():
        if v.dtype.kind != "f" or np.isfinite(v).all():
            continue
        i = int(np.argmax(~np.isfinite(v)))
        if first is None or i < first[0]:
            first = (i, name, float(v[i]))
    if first is not None:
        i, name, value = first
        raise NumericalError(f"simulation diverged at t = {t[i]:.4f} s: {name} = {value} "
                             "(not finite)")

"""The ``cross_validation`` entry of the identification summary (summary.json): the
leave-one-log-out folds of :mod:`pvtool.identify.evaluation.crossval`, one
:class:`CrossValidationFold` per identification log, and their reading with the checks
of :mod:`pvtool.identify.results.summary` (one-line ``InputError`` naming the file and the key).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pvtool.errors import InputError
from pvtool.jsondoc import key, num_list, num_or_none
from pvtool.model.params import VALVE_NAMES


@dataclass(frozen=True)
class CrossValidationFold:
    """One fold of the leave-one-log-out cross-validation: the identification log left
    out (``file``, its name) and the logs the fold's model was fitted on
    (``fitted_on``); the free-run NRMSE fit % of P1 and P2 of that model on the left-out
    log (as in :class:`~pvtool.identify.results.summary.ValidationSummary`); the model's beta
    (Pa) and the deadbands of v1..v5 (V; None where the fold did not identify one);
    ``reason``: None when the fold was fitted and validated, else its one-line error
    (then the fits are None, and beta and the deadbands too when it could not be
    fitted: ``deadbands`` empty)."""

    file: str
    fitted_on: tuple[str, ...]
    fit_P1: float | None = field(default=None, metadata={"unit": "%"})
    fit_P2: float | None = field(default=None, metadata={"unit": "%"})
    beta: float | None = field(default=None, metadata={"unit": "Pa"})
    deadbands: tuple[float | None, ...] = field(default=(), metadata={"unit": "V"})
    reason: str | None = None


def parse_folds(src: str, d: Any) -> tuple[CrossValidationFold, ...] | None:
    """The ``cross_validation`` entry read from summary.json: None when null or absent
    (no cross-validation, or a file written before it existed), else the folds."""
    if d is None:
        return None
    if not isinstance(d, list):
        raise InputError(f"{src}: key 'cross_validation' must be a list of folds or null")
    return tuple(_fold(src, f, f"cross_validation[{i}]") for i, f in enumerate(d))


def _fold(src: str, d: Any, w: str) -> CrossValidationFold:
    names = key(src, d, "fitted_on", list, w)
    if not names or not all(isinstance(n, str) for n in names):
        raise InputError(f"{src}: key '{w}.fitted_on' must be a list of file names")
    reason = d.get("reason")
    if reason is not None and not isinstance(reason, str):
        raise InputError(f"{src}: key '{w}.reason' must be a string or null")
    dbs = () if d.get("deadbands") in (None, []) else num_list(
        src, d, "deadbands", w, nullable=True, length=len(VALVE_NAMES))
    return CrossValidationFold(
        file=key(src, d, "file", str, w), fitted_on=tuple(names),
        fit_P1=num_or_none(src, d, "fit_P1", w), fit_P2=num_or_none(src, d, "fit_P2", w),
        beta=num_or_none(src, d, "beta", w), deadbands=dbs, reason=reason)

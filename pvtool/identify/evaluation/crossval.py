"""Leave-one-log-out cross-validation of the identification.

With two or more identification logs, each log k in turn is left out: the model is
fitted on the other logs by the same code as the main fit
(:func:`~pvtool.identify.estimation.fit.fit_logs`: subset choice, both stages, the
identified model) and validated by a free run on log k
(:func:`~pvtool.identify.evaluation.validate.validate`, the held-out log's validation).
Each fold gives the NRMSE fit % of P1 and P2 on the left-out log and the fold's beta and
deadbands, so the spread of the estimates over the folds shows how much they depend on
which logs were fitted. A fold the other logs cannot identify (no valve excited), or
that cannot be validated, is recorded with its reason instead of failing the
identification. It costs one more fit per log.
"""

from __future__ import annotations

from collections.abc import Sequence

from pvtool.errors import InputError
from pvtool.identify.estimation.fit import Fit, Progress, fit_logs
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.evaluation.validate import validate
from pvtool.identify.results.folds import CrossValidationFold
from pvtool.identify.settings import IdentifySettings
from pvtool.jsondoc import finite_or_none
from pvtool.model.params import Rig


def leave_one_log_out(preps: Sequence[Prepared], rig: Rig, settings: IdentifySettings,
                      step: Progress | None = None) -> tuple[CrossValidationFold, ...]:
    """The folds of leave-one-log-out cross-validation, in the order of ``preps``.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs, at least two (one sample time).
    rig : Rig
        The nominal rig.
    settings : IdentifySettings
        The method's settings (those of the main fit).
    step : callable, optional
        Called with a label after each fold.

    Returns
    -------
    tuple of CrossValidationFold
        Per log the fold that left it out (fit %, beta in Pa, deadbands in V, or the
        reason it could not be fitted or validated).
    """
    if len(preps) < 2:
        raise ValueError("leave-one-log-out needs at least two logs")
    folds = []
    for k, held in enumerate(preps):
        folds.append(_fold(held, [p for j, p in enumerate(preps) if j != k], rig, settings))
        if step is not None:
            step(f"cross-validation without {held.path.name}")
    return tuple(folds)


def _fold(held: Prepared, rest: list[Prepared], rig: Rig, settings: IdentifySettings
          ) -> CrossValidationFold:
    """Fit on ``rest``, validate on ``held``."""
    name, names = held.path.name, tuple(p.path.name for p in rest)
    try:
        fit = fit_logs(rest, rig, settings)
    except InputError as err:
        return CrossValidationFold(file=name, fitted_on=names, reason=_reason(err))
    beta, deadbands = _estimates(fit)
    try:
        val = validate(held, fit.ident_rig, fit.model, settings)
    except InputError as err:
        return CrossValidationFold(file=name, fitted_on=names, beta=beta,
                                   deadbands=deadbands, reason=_reason(err))
    return CrossValidationFold(file=name, fitted_on=names,
                               fit_P1=finite_or_none(val.fit_P1),
                               fit_P2=finite_or_none(val.fit_P2), beta=beta,
                               deadbands=deadbands)


def _estimates(fit: Fit) -> tuple[float, tuple[float | None, ...]]:
    """beta (Pa) and the deadbands (V; None where not identified) of a fold's model."""
    s1, valves = fit.s1, fit.ident_rig.valves
    return float(fit.ident_rig.fluid.beta), tuple(
        float(v.deadband) if s1.deadband_estimated(i) else None
        for i, v in enumerate(valves))


def _reason(err: InputError) -> str:
    """The error's one line, without the command's prefix."""
    return str(err).removeprefix("identify: ")

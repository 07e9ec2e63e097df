"""The identification summary, built once from everything the identification found.

:func:`build_summary` writes the :class:`~pvtool.identify.results.summary.IdentificationSummary`
(the schema of summary.json) from the :class:`Findings` of
:func:`pvtool.identify.pipeline.identify`: the fit, the estimates with their
uncertainty, the validation on the held-out log and on the full logs of a subset fit,
the cross-validation folds, the inputs, the notices and the wall times. Every entry is
set here, once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pvtool import __version__
from pvtool.identify.estimation.fit import Fit
from pvtool.identify.estimation.subset import Subset
from pvtool.identify.evaluation.validate import Validation
from pvtool.identify.parameters import Estimate, ParameterSet
from pvtool.identify.results.folds import CrossValidationFold
from pvtool.identify.results.summary import (
    Autocorrelation,
    CrossCorrelation,
    EquationErrorFit,
    Excitation,
    IdentificationSummary,
    InputFile,
    Stage1Summary,
    Stage2Summary,
    SubsetSummary,
    SupplySummary,
    Timing,
    ValidationSummary,
    ValveSummary,
)
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty.compose import Uncertainty
from pvtool.jsondoc import finite_or_none
from pvtool.model.params import VALVE_NAMES


@dataclass(frozen=True, eq=False)
class Findings:
    """What the identification found: the fit and its uncertainty, the estimates of the
    identified model, the identification logs' names and cavitation counts, the
    validation (None without a held-out log) and its file, the free-run NRMSE fit % of
    P1, P2 on each identification log in full (None without a subset), the
    cross-validation folds (None without), the inputs, the notices and the wall times."""

    fit: Fit
    uncertainty: Uncertainty
    estimates: ParameterSet[Estimate]
    files: tuple[str, ...]
    cavitation: dict[str, int]
    validation: Validation | None
    validation_file: str | None
    full_log_fits: Sequence[tuple[float, float]] | None
    folds: tuple[CrossValidationFold, ...] | None
    inputs: tuple[InputFile, ...]
    notices: tuple[str, ...]
    timing: Timing


def _valve(f: Findings, i: int) -> ValveSummary:
    """Valve ``i``'s entry: its deadband's estimate and its table's, knot by knot."""
    knots = f.estimates.K[i]
    return ValveSummary(
        identified=bool(f.fit.s1.free.valves[i]),
        deadband=f.estimates.deadbands[i],
        opening_grid=tuple(float(g) for g in f.fit.rig.valves[i].opening_grid),
        K=tuple(e.value for e in knots),
        K_stderr=tuple(e.stderr for e in knots),
        K_nominal=tuple(e.nominal for e in knots),
        knot_identified=tuple(e.identified for e in knots),
        knot_samples=tuple(int(c) for c in f.fit.s1.knot_samples[i]),
        K_status=tuple(e.status for e in knots),
        K_ci95_low=tuple(None if e.ci95 is None else e.ci95[0] for e in knots),
        K_ci95_high=tuple(None if e.ci95 is None else e.ci95[1] for e in knots),
    )


def _subset(subset: Subset, files: tuple[str, ...],
            full: Sequence[tuple[float, float]] | None) -> SubsetSummary:
    """The ``subset`` entry: what was fitted, and the fits on the full logs."""
    return SubsetSummary(
        used=subset.used, budget_s=subset.budget_s, segment_s=subset.segment_s,
        files=files, seconds_used=subset.seconds_used,
        seconds_total=subset.seconds_total, segments=subset.segments,
        full_log_fit_P1=tuple(finite_or_none(x[0]) for x in full) if full else (),
        full_log_fit_P2=tuple(finite_or_none(x[1]) for x in full) if full else ())


def _residuals(val: Validation | None, file: str | None, max_points: int
               ) -> tuple[ValidationSummary | None, Autocorrelation | None,
                          CrossCorrelation | None]:
    """The ``validation``, ``residual_autocorr`` and ``residual_crosscorr`` entries."""
    if val is None or file is None:
        return None, None, None
    acf = Autocorrelation(tuple(float(x) for x in val.lags_s),
                          tuple(float(x) for x in val.acf_P1),
                          tuple(float(x) for x in val.acf_P2))
    ccf = CrossCorrelation("xLd (cylinder velocity)",
                           *(tuple(float(x) for x in a) for a in (
                               val.ccf_lags_s, val.ccf_P1, val.ccf_P2)),
                           band=val.ccf_band)
    return val.summary(file, max_points), acf, ccf


def build_summary(f: Findings, settings: IdentifySettings) -> IdentificationSummary:
    """The summary of the findings ``f`` (module docstring)."""
    fit, unc = f.fit, f.uncertainty
    s1, s2, rig, ident = fit.s1, fit.s2, fit.rig, fit.ident_rig
    if f.validation is not None:
        eq = EquationErrorFit(finite_or_none(f.validation.eq_fit_P1),
                              finite_or_none(f.validation.eq_fit_P2), "validation")
    else:
        eq = EquationErrorFit(finite_or_none(s1.fit[0]), finite_or_none(s1.fit[1]),
                              "identification")
    vsummary, acf, ccf = _residuals(f.validation, f.validation_file,
                                    settings.validation.max_points)
    return IdentificationSummary(
        pvtool_version=__version__,
        inputs=f.inputs,
        beta=f.estimates.beta,
        alpha0=f.estimates.alpha0,
        valves={name: _valve(f, i) for i, name in enumerate(VALVE_NAMES)},
        supply=SupplySummary(Ps=ident.supply.Ps, Pt=ident.supply.Pt,
                             Ps_nominal=float(rig.supply.Ps), Pt_nominal=float(rig.supply.Pt)),
        validation=vsummary,
        equation_error=eq,
        residual_autocorr=acf, residual_crosscorr=ccf,
        stage1=Stage1Summary(beta=s1.params.beta, deadbands=tuple(s1.params.deadbands),
                             fit_head=finite_or_none(s1.fit[0]),
                             fit_rod=finite_or_none(s1.fit[1])),
        stage2=Stage2Summary(iterations=s2.iterations, converged=s2.converged,
                             samples=s2.n_samples, rms_P1=s2.rms[0], rms_P2=s2.rms[1],
                             fit_P1=finite_or_none(s2.fit[0]),
                             fit_P2=finite_or_none(s2.fit[1]),
                             stage1_cov_scale=float(unc.stage1_scale),
                             grid_knots=unc.grid_knots, grid_se_rel_max=unc.grid_se_rel_max),
        excitation=Excitation(dict(f.cavitation)),
        notices=f.notices,
        timing_s=f.timing,
        subset=_subset(fit.subset, f.files, f.full_log_fits),
        cross_validation=f.folds,
    )

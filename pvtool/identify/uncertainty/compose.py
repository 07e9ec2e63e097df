"""The uncertainty of a fit, composed from what the stages return.

:func:`uncertainty` takes what the stages return (stage 1's result, stage 2's optimum and
the data stage 1 fitted) and adds up the terms
(docs/identification.md, "Uncertainty"):

1. stage 2's robust sandwich of its free parameters, the frozen values exact
   (:mod:`~pvtool.identify.uncertainty.sandwich`), from the curvature and the scores at
   the optimum in the directions of all parameters, free, frozen and the deadbands stage
   1 left nominal (:meth:`~pvtool.identify.estimation.output_error.Stage2Optimum.information`);
2. where stage 2 froze a value or stage 1 left a deadband nominal, the two-step term
   (:mod:`~pvtool.identify.uncertainty.twostep`) of stage 1's covariance of those values,
   scaled by its discrepancy with stage 2 (:mod:`~pvtool.identify.uncertainty.stage1`);
3. the flow tables' grid term on the knots that carry a standard error
   (:mod:`~pvtool.identify.uncertainty.gridterm`);

and gives each quantity its status (:mod:`~pvtool.identify.uncertainty.status`).
:func:`estimates` turns values, standard errors and statuses into the
:class:`~pvtool.identify.parameters.Estimate` of every quantity, with its nominal value
and 95 % interval: what the summary, the model file and the export carry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvtool.identify.estimation.continuity import Stacked
from pvtool.identify.estimation.equation_error import Stage1Result
from pvtool.identify.estimation.fit import Fit, knots_identified
from pvtool.identify.estimation.output_error import Stage2Optimum
from pvtool.identify.parameters import (
    ESTIMATED,
    NOMINAL,
    WITH_STDERR,
    Estimate,
    ParameterSet,
    ci95,
)
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty.gridterm import grid_figures, grid_variance
from pvtool.identify.uncertainty.sandwich import robust_covariance, white_covariance
from pvtool.identify.uncertainty.stage1 import frozen_covariance, nominal_deadbands
from pvtool.identify.uncertainty.status import at_bounds, parameter_status, prior_status
from pvtool.identify.uncertainty.twostep import two_step
from pvtool.model.params import Rig


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """The uncertainty of a fit: per quantity its robust standard error (Pa, -, V,
    m^3/s/sqrt(Pa); every term) and status, the factor on stage 1's covariance, the
    number of knots with a grid term and its largest standard deviation over the valve's
    full-open gain; and, in the pressure model's vector order, the covariance ``cov_p``
    (every term), stage 2's own ``cov_p_stage2`` (frozen values exact, no grid term),
    ``cov_p_white`` (white residuals, for comparison) and the grid term's variance
    ``grid_var``."""

    stderr: ParameterSet[float]
    status: ParameterSet[str]
    stage1_scale: float
    grid_knots: int
    grid_se_rel_max: float
    cov_p: np.ndarray
    cov_p_stage2: np.ndarray
    cov_p_white: np.ndarray
    grid_var: np.ndarray


def uncertainty(s1: Stage1Result, opt: Stage2Optimum, st: Stacked, rig: Rig,
                settings: IdentifySettings) -> Uncertainty:
    """The uncertainty of stage 2's optimum ``opt`` from stage 1's result ``s1`` on the
    logs ``st`` (module docstring); ``rig``: the nominal rig."""
    layout = opt.layout
    nom = nominal_deadbands(s1, layout)
    M = np.hstack([opt.full.M, nom])
    keep = np.concatenate([opt.keep, np.zeros(nom.shape[1], dtype=bool)])
    info = opt.information(M)
    own = info.restricted(keep)
    cov_th, cov_p2 = robust_covariance(own, M[:, keep], settings.output_error.interval_s,
                                       settings.uncertainty.hac_s)
    status = parameter_status(opt.par, opt.theta, own.H)
    cov_p, c2 = cov_p2, 1.0
    if not keep.all():
        V1, c2 = frozen_covariance(st, rig, s1, opt.full, opt.keep, opt.theta, settings)
        cov_all, _ = two_step(cov_th, info.H, keep, V1, at_bounds(opt.par, opt.theta))
        cov_p = M @ cov_all @ M.T
        status = prior_status(status, M, keep, np.diag(cov_all), nom.shape[1])
    named_status = layout.named(status, k0=ESTIMATED)
    grid = grid_variance(opt.params, named_status, rig)
    gvar = layout.vector(grid)
    cov_p = cov_p + np.diag(gvar)
    grid_knots, grid_rel = grid_figures(opt.params, grid)
    dof = max(1, opt.n_res - opt.theta.size - 2 * opt.n_windows)
    return Uncertainty(
        stderr=layout.named(np.sqrt(np.maximum(np.diag(cov_p), 0.0))), status=named_status,
        stage1_scale=float(c2), grid_knots=grid_knots, grid_se_rel_max=grid_rel,
        cov_p=cov_p, cov_p_stage2=cov_p2, grid_var=gvar,
        cov_p_white=white_covariance(own.H, opt.par.M, opt.rss, dof))


def _scalar(value: float, nominal: float, se: float, status: str, rel_max: float
            ) -> Estimate:
    """The :class:`Estimate` of a scalar (beta, alpha0): identified with a relative
    standard error up to ``rel_max``."""
    with_se = status in WITH_STDERR
    return Estimate(value=float(value), stderr=se if with_se else None,
                    nominal=float(nominal), status=status,
                    identified=bool(se <= rel_max * value),
                    ci95=ci95(float(value), se) if with_se else None)


def _knots(fit: Fit, unc: Uncertainty, i: int) -> tuple[Estimate, ...]:
    """The :class:`Estimate` of each knot of valve ``i``: ``K[0] = 0`` exact, the others
    with their status where identified (None where not: their values are nominal)."""
    kid = knots_identified(fit.s1, i)
    K, K_nom = fit.ident_rig.valves[i].K, fit.rig.valves[i].K
    out = [Estimate(value=float(K[0]), stderr=0.0, nominal=float(K_nom[0]), identified=True,
                    status=ESTIMATED)]
    for j in range(1, len(K)):
        st = unc.status.K[i][j] if kid[j] else None
        se = float(unc.stderr.K[i][j]) if st in WITH_STDERR else None
        out.append(Estimate(value=float(K[j]), stderr=se, nominal=float(K_nom[j]),
                            identified=kid[j], status=st, ci95=ci95(float(K[j]), se)))
    return tuple(out)


def _deadband(fit: Fit, unc: Uncertainty, i: int, settings: IdentifySettings) -> Estimate:
    """The :class:`Estimate` of valve ``i``'s deadband. A deadband stage 1 left nominal
    is ``nominal`` with the design range as its standard error; so is the deadband of a
    valve not identified at all (no fit saw it)."""
    value, nominal = fit.ident_rig.valves[i].deadband, fit.rig.valves[i].deadband
    if fit.s1.free.valves[i]:
        st = unc.status.deadbands[i]
        se = float(unc.stderr.deadbands[i]) if st in WITH_STDERR else None
    else:
        st, se = NOMINAL, settings.uncertainty.nominal_deadband_sd
    return Estimate(value=float(value), stderr=se, nominal=float(nominal),
                    identified=fit.s1.deadband_estimated(i), status=st,
                    ci95=ci95(float(value), se))


def estimates(fit: Fit, unc: Uncertainty, settings: IdentifySettings
              ) -> ParameterSet[Estimate]:
    """The :class:`Estimate` of every quantity of the identified model: its value (the
    identified model's), standard error and status (``unc``), nominal value (the nominal
    rig's) and 95 % interval."""
    ident, rig = fit.ident_rig, fit.rig
    rel_max = settings.equation_error.knot_rel_stderr_max
    return ParameterSet(
        beta=_scalar(ident.fluid.beta, rig.fluid.beta, float(unc.stderr.beta),
                     unc.status.beta, rel_max),
        alpha0=_scalar(ident.fluid.alpha0, rig.fluid.alpha0, float(unc.stderr.alpha0),
                       unc.status.alpha0, rel_max),
        deadbands=tuple(_deadband(fit, unc, i, settings) for i in range(len(rig.valves))),
        K=tuple(_knots(fit, unc, i) for i in range(len(rig.valves))))

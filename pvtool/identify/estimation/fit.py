"""One fit of the model to a set of identification logs: the estimator code path shared
by :func:`pvtool.identify.pipeline.identify` (the main fit) and the leave-one-log-out
folds of :mod:`pvtool.identify.evaluation.crossval`.

:func:`fit_logs` chooses the data to fit (:func:`~pvtool.identify.estimation.subset.select`),
runs stage 1 (:mod:`~pvtool.identify.estimation.equation_error`) and stage 2 from its
starts (:mod:`~pvtool.identify.estimation.starts`), and builds the identified model
(:func:`identified_rig`). The uncertainty of the fit is computed from it afterwards
(:mod:`pvtool.identify.uncertainty`), where it is wanted.

The identified model is the rig schema with the identified values: ``fluid.beta`` and
``fluid.alpha0``, each identified valve's ``deadband`` and ``K`` (over the nominal
``opening_grid``; knots not identified keep their nominal values, raised where needed to
keep the table monotone), and ``supply.Ps`` / ``supply.Pt`` set to the medians of the
measured supply and tank pressures. Valves not identified keep their nominal map and
deadband.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.errors import InputError
from pvtool.identify.estimation.continuity import Stacked, stack
from pvtool.identify.estimation.equation_error import Stage1Result, equation_error
from pvtool.identify.estimation.knots import fill_table
from pvtool.identify.estimation.output_error import Stage2Optimum
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.estimation.pressure_model import PressureModel
from pvtool.identify.estimation.starts import Refit, best_fit
from pvtool.identify.estimation.subset import Subset, select
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.settings import IdentifySettings
from pvtool.model.params import VALVE_NAMES, Rig
from pvtool.model.rigfile import validate_rig

#: Called with a label after each step of a long computation.
Progress = Callable[[str], None]
#: The label :func:`fit_logs` marks the end of the subset choice with.
SELECTED = "subset"


@dataclass(frozen=True, eq=False)
class Fit:
    """One fit: the nominal rig, the results of both stages (stage 1's of the start kept),
    the pressure model, the identified model, the subset fitted, the data fitted as
    stage 1 stacked it (None in a :meth:`lean` fit), and the other starts tried
    (:class:`Refit`; empty if none)."""

    rig: Rig
    s1: Stage1Result
    s2: Stage2Optimum
    model: PressureModel
    ident_rig: Rig
    subset: Subset
    stacked: Stacked | None
    refits: tuple[Refit, ...] = ()

    def lean(self) -> Fit:
        """The same fit without the data it was fitted on (the stacked logs and stage
        2's windows), once its uncertainty is known: a long log's copies need not wait
        for the validation on the full logs."""
        return dataclasses.replace(self, s2=self.s2.lean(), stacked=None)


def fit_logs(preps: Sequence[Prepared], rig: Rig, settings: IdentifySettings,
             mark: Progress | None = None) -> Fit:
    """Fit beta, alpha0, the deadbands and the flow tables to the identification logs.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs (one sample time).
    rig : Rig
        The nominal rig.
    settings : IdentifySettings
        The method's settings.
    mark : callable, optional
        Called with :data:`SELECTED` after the subset choice, then ``"equation error"``
        and ``"output error"`` after the two stages.

    Raises
    ------
    InputError
        The logs excite no valve.
    """
    mark = mark or (lambda _: None)
    fit_preps, subset = select(preps, rig, settings)
    mark(SELECTED)
    st = stack(fit_preps, rig)
    s1 = stage1(st, [p.path.name for p in preps], rig, settings)
    mark("equation error")
    model = PressureModel(rig, preps[0].dt, settings.output_error)
    best, refits = best_fit(fit_preps, st, rig, s1, model, settings)
    mark("output error")
    return Fit(rig=rig, s1=best.s1, s2=best.s2, model=model, subset=subset, stacked=st,
               refits=refits, ident_rig=identified_rig(rig, best.s1, best.s2.params, preps))


def stage1(st: Stacked, names: Sequence[str], rig: Rig, settings: IdentifySettings
           ) -> Stage1Result:
    """The equation-error stage on ``st`` (the logs ``names`` or their subset);
    InputError when it can identify no valve."""
    s1 = equation_error(st, rig, settings.equation_error)
    if not any(s1.free.valves):
        raise InputError(
            "identify: no valve is opened beyond its deadband at a varying pressure drop "
            f"for {settings.equation_error.valve_seconds_min} s in " + ", ".join(names)
            + "; nothing can be identified")
    return s1


def identified_rig(rig: Rig, s1: Stage1Result, values: ParameterSet[float],
                   preps: Sequence[Prepared]) -> Rig:
    """The identified model (see the module docstring).

    Parameters
    ----------
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        Stage 1's result (the free set, which deadbands are estimated).
    values : ParameterSet of float
        Stage 2's values (Pa, -, V, m^3/s/sqrt(Pa)).
    preps : sequence of Prepared
        The identification logs (median supply and tank pressures, Pa).

    Returns
    -------
    Rig
        ``rig`` with the identified beta (Pa), alpha0 (-), deadbands (V), tables
        (m^3/s/sqrt(Pa)) and supply pressures (Pa), checked.
    """
    tables = tuple(fill_table(v, np.asarray(values.K[i]), s1.free.knots[i], s1.free.valves[i])
                   for i, v in enumerate(rig.valves))
    dbs = tuple(float(values.deadbands[i]) if s1.deadband_estimated(i) else v.deadband
                for i, v in enumerate(rig.valves))
    model = ParameterSet(beta=float(values.beta), alpha0=float(values.alpha0),
                         deadbands=dbs, K=tables).on_rig(rig)
    Ps = float(np.median(np.concatenate([p.Ps for p in preps])))
    Pt = float(np.median(np.concatenate([p.Pt for p in preps])))
    ident_rig = dataclasses.replace(model, name=f"{rig.name} (identified)",
                                    supply=dataclasses.replace(rig.supply, Ps=Ps, Pt=Pt))
    validate_rig(ident_rig, "identified model")
    return ident_rig


def knots_identified(s1: Stage1Result, i: int) -> list[bool]:
    """Which knots of valve ``i`` are identified (K[0] = 0 is exact and counts)."""
    ident = s1.free.valves[i]
    return [True] + [bool(ident and f) for f in s1.free.knots[i][1:]]


def fit_notices(fit: Fit, settings: IdentifySettings) -> list[str]:
    """What the fit says of itself: what was not identified, the bounds reached, the
    iteration limit, the supply pressures, and the other starts tried."""
    rig, ident_rig, s1 = fit.rig, fit.ident_rig, fit.s1
    bound = settings.output_error.db_bound
    notices = []
    for i, (name, v) in enumerate(zip(VALVE_NAMES, rig.valves, strict=True)):
        if not s1.free.valves[i]:
            notices.append(f"{name}: not identified (not opened beyond its deadband long "
                           "enough at a real pressure drop): nominal map and deadband kept")
            continue
        kid = knots_identified(s1, i)
        missing = [j for j in range(1, len(kid)) if not kid[j]]
        if missing:
            notices.append(f"{name}: knots at "
                           + ", ".join(f"{v.opening_grid[j]:g}" for j in missing)
                           + " V above the deadband not identified (too little data): "
                           "nominal values kept (raised to stay monotone)")
        if not s1.deadband_identified[i]:
            notices.append(f"{name}: deadband not identified (too little data just "
                           "above it): nominal deadband kept")
        elif abs(ident_rig.valves[i].deadband - s1.params.deadbands[i]) >= bound - 1e-6:
            notices.append(f"{name}: the output-error deadband reached its bound "
                           f"({bound} V from the equation-error value)")
    if not fit.s2.converged:
        notices.append("output error: Gauss-Newton stopped at its iteration limit")
    Ps, Pt = ident_rig.supply.Ps, ident_rig.supply.Pt
    notices.append("supply.Ps and supply.Pt of the model are the medians of the measured "
                   f"supply and tank pressures ({Ps / 1e6:.4g} MPa, {Pt / 1e5:.3g} bar)")
    return notices + [r.text() for r in fit.refits]

"""One fit of the model to a set of identification logs, and its free-run validation:
the estimator code path shared by :func:`pvtool.identify.pipeline.identify` (the main
fit) and the leave-one-log-out folds of :mod:`pvtool.identify.crossval`.

:func:`fit_logs` chooses the data to fit (:func:`~pvtool.identify.subset.select`), runs
the equation-error stage (:mod:`~pvtool.identify.equation_error`) and the output-error
stage (:mod:`~pvtool.identify.output_error`) and builds the identified model
(:func:`identified_rig`); :func:`validation` free-runs a model on a log
(:mod:`~pvtool.identify.validate`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.errors import InputError
from pvtool.identify.continuity import stack
from pvtool.identify.equation_error import VALVE_SECONDS_MIN, Stage1Result, equation_error
from pvtool.identify.knots import fill_table
from pvtool.identify.output_error import Stage2Result
from pvtool.identify.preprocess import Prepared
from pvtool.identify.pressure_model import Layout, PressureModel
from pvtool.identify.refits import Refit, checked_stage2
from pvtool.identify.subset import Subset, select
from pvtool.identify.validate import Validation, validate
from pvtool.model.params import Rig
from pvtool.model.rigfile import validate_rig

#: Called with a label after each step of a long computation.
Progress = Callable[[str], None]
#: The label :func:`fit_logs` marks the end of the subset choice with.
SELECTED = "subset"


@dataclass(frozen=True, eq=False)
class Fit:
    """The results of both stages, the pressure model (its layout orders the parameter
    vector), the identified model, the subset fitted and stage 2's refits from other
    stage-1 deadbands (:mod:`~pvtool.identify.refits`; empty if none was tried)."""

    s1: Stage1Result
    s2: Stage2Result
    model: PressureModel
    ident_rig: Rig
    subset: Subset
    refits: tuple[Refit, ...] = ()


def fit_logs(preps: Sequence[Prepared], rig: Rig, mark: Progress | None = None) -> Fit:
    """Fit beta, the deadbands and the flow tables to the identification logs ``preps``.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs (one sample time).
    rig : Rig
        The nominal rig.
    mark : callable, optional
        Called with :data:`SELECTED` after the subset choice, then ``"equation error"``
        and ``"output error"`` after the two stages.

    Raises
    ------
    InputError
        The logs excite no valve.
    """
    mark = mark or (lambda _: None)
    fit_preps, subset = select(preps, rig)
    mark(SELECTED)
    s1 = stage1([p.path.name for p in preps], rig, fit_preps)
    mark("equation error")
    model = PressureModel(rig, preps[0].dt)
    s1, s2, refits = checked_stage2(fit_preps, rig, s1, model)
    del fit_preps
    mark("output error")
    return Fit(s1=s1, s2=s2, model=model, subset=subset, refits=refits,
               ident_rig=identified_rig(rig, s1, s2, model.layout, preps))


def stage1(names: Sequence[str], rig: Rig, fit_preps: list[Prepared]) -> Stage1Result:
    """The equation-error stage on ``fit_preps`` (the logs ``names`` or their subset);
    InputError when it can identify no valve."""
    s1 = equation_error(stack(fit_preps, rig), rig)
    if not any(s1.free.valves):
        raise InputError(
            "identify: no valve is opened beyond its deadband at a varying pressure drop "
            f"for {VALVE_SECONDS_MIN} s in " + ", ".join(names)
            + "; nothing can be identified")
    return s1


def identified_rig(rig: Rig, s1: Stage1Result, s2: Stage2Result, layout: Layout,
                   preps: Sequence[Prepared]) -> Rig:
    """The identified model (see :mod:`pvtool.identify.pipeline`).

    Parameters
    ----------
    rig : Rig
        The nominal rig.
    s1, s2 : Stage1Result, Stage2Result
        The results of the two stages (free set; parameter vector of ``layout``).
    layout : Layout
        Positions in the parameter vector.
    preps : sequence of Prepared
        The identification logs (median supply and tank pressures, Pa).

    Returns
    -------
    Rig
        ``rig`` with the identified beta (Pa), alpha0 (-), deadbands (V), tables
        (m^3/s/sqrt(Pa)) and
        supply pressures (Pa), checked.
    """
    beta, dbs, K_fit = layout.unpack(s2.p)
    valves = []
    for i, v in enumerate(rig.valves):
        ident = s1.free.valves[i]
        K = fill_table(v, K_fit[i], s1.free.knots[i], ident)
        valves.append(dataclasses.replace(v, K=K, deadband=float(dbs[i])
                                          if s1.deadband_estimated(i) else v.deadband))
    Ps = float(np.median(np.concatenate([p.Ps for p in preps])))
    Pt = float(np.median(np.concatenate([p.Pt for p in preps])))
    ident_rig = dataclasses.replace(
        rig, name=f"{rig.name} (identified)",
        fluid=dataclasses.replace(rig.fluid, beta=float(beta),
                                  alpha0=float(s2.p[layout.air])),
        supply=dataclasses.replace(rig.supply, Ps=Ps, Pt=Pt), valves=tuple(valves))
    validate_rig(ident_rig, "identified model")
    return ident_rig


def validation(val_prep: Prepared, ident_rig: Rig, model: PressureModel) -> Validation:
    """Free-run validation of the identified model on the log ``val_prep`` (with the
    identification's pressure model when the sample times agree)."""
    vmodel = model if abs(val_prep.dt - model.dt) <= 1e-9 * model.dt else PressureModel(
        ident_rig, val_prep.dt)
    valves = ident_rig.valves
    p_model = model.layout.pack(ident_rig.fluid.beta, [v.deadband for v in valves],
                                [v.K for v in valves], ident_rig.fluid.alpha0)
    return validate(val_prep, ident_rig, p_model, vmodel)

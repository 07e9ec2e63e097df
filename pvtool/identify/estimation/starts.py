"""Stage 2 from several starts, and the one criterion that keeps one fit.

Stage 2 (:mod:`~pvtool.identify.estimation.output_error`) refines stage 1 locally
(deadbands within ``db_bound`` V), so a stage-1 deadband that is off by more stays off.
:func:`best_fit` runs both stages from each start in turn and keeps one candidate by one
criterion (:func:`better`): the fewest tables that start flat on a valve with an
estimated deadband (:func:`flat_start_valves`: such a table is not admissible, the
deadband being the command below which the valve is closed, and this valve stays closed
a grid step above it; stage 1's search rejects such tables for that reason), then the
lowest mean squared residual of P1 and P2 (the candidates' shooting windows may differ a
little, as their free sets do). The starts, in order:

* **Stage 1's search**: the deadbands stage 1 found.
* **Joint fit**: stage 1's deadbands moved to where its joint fit's residual is lower
  (:func:`~pvtool.identify.estimation.deadbands.joint_check`); stage 1's tables are
  fitted for them without its search.
* **Flat start**: for each valve whose table in the fit kept so far starts flat (nearly
  the same flow map as the table one grid step higher with the deadband there: stage 2's
  Gauss-Newton can end so from a stage-1 deadband that was already low), both stages
  again with that deadband one grid step higher.

Each of the other starts can be switched off
(:class:`~pvtool.identify.settings.StartsSettings`). What was tried is returned as
:class:`Refit` records, which the identification prints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pvtool.identify.estimation.continuity import Problem, Stacked
from pvtool.identify.estimation.deadbands import joint_check
from pvtool.identify.estimation.equation_error import Stage1Result, equation_error
from pvtool.identify.estimation.knots import valid_start
from pvtool.identify.estimation.output_error import Stage2Optimum, output_error
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.estimation.pressure_model import PressureModel
from pvtool.identify.settings import IdentifySettings
from pvtool.model.params import VALVE_NAMES, Rig

#: Kinds of :class:`Refit`.
JOINT_FIT, FLAT_START = "joint fit", "flat start"


@dataclass(frozen=True, eq=False)
class Candidate:
    """Both stages from one start: stage 1's result (its deadbands are the start), stage
    2's optimum, and the valves whose table in it starts flat (:func:`flat_start_valves`)."""

    s1: Stage1Result
    s2: Stage2Optimum
    flat: tuple[int, ...]

    @property
    def mean_square(self) -> float:
        """The mean squared residual of P1 and P2 (Pa^2, up to a factor 2)."""
        return _mean_square(self.s2.rms)


def better(b: Candidate, a: Candidate) -> bool:
    """The criterion of the module docstring: whether ``b`` is kept over ``a``."""
    return (len(b.flat), b.mean_square) < (len(a.flat), a.mean_square)


@dataclass(frozen=True)
class Refit:
    """Both stages again from another start: why (:data:`JOINT_FIT` or
    :data:`FLAT_START`), the valves moved (0..4), their deadbands before and at the
    refit's start (V), the residual RMS of P1, P2 before and after (Pa), and whether the
    refit was kept (:func:`better`: with a higher residual only for fewer tables that
    start flat, and not with a lower one for more)."""

    kind: str
    valves: tuple[int, ...]
    db_before: tuple[float, ...]
    db_start: tuple[float, ...]
    rms_before: tuple[float, float]
    rms_after: tuple[float, float]
    kept: bool

    def text(self) -> str:
        """The notice printed by ``pvtool identify``."""
        names = ", ".join(VALVE_NAMES[i] for i in self.valves)
        moves = ", ".join(f"{VALVE_NAMES[i]} {a:.3f} -> {b:.3f} V" for i, a, b in zip(
            self.valves, self.db_before, self.db_start, strict=True))
        why = ("stage 1's deadbands scored against its joint fit moved" if self.kind == JOINT_FIT
               else "stage 2 ended with a flat first table segment (nearly the same map "
                    "with the deadband a grid step higher)")
        a, b = self.rms_before, self.rms_after
        lower = _mean_square(b) < _mean_square(a)
        if self.kept:
            verdict = ("refit kept" if lower else
                       "refit kept: its table rises from its deadband, the first fit's did not")
        else:
            verdict = ("not lower: first fit kept" if not lower else
                       "first fit kept: the refit's table starts flat")
        return (f"{names}: {why}; refitted from {moves}: residual RMS "
                f"P1 {a[0]:.0f} -> {b[0]:.0f} Pa, P2 {a[1]:.0f} -> {b[1]:.0f} Pa, {verdict}")


def _mean_square(rms: tuple[float, float]) -> float:
    """The mean squared residual of P1 and P2 (Pa^2) from their RMS values ``rms``."""
    return float(rms[0] ** 2 + rms[1] ** 2)


def flat_start_valves(s1: Stage1Result, s2: Stage2Optimum, rig: Rig,
                      settings: IdentifySettings) -> tuple[int, ...]:
    """The valves whose deadband stage 1 estimated and whose table in stage 2's optimum
    starts flat (:func:`~pvtool.identify.estimation.knots.valid_start`)."""
    return tuple(i for i, v in enumerate(rig.valves)
                 if s1.deadband_estimated(i)
                 and not valid_start(s2.params.K[i], v.opening_grid, settings.equation_error))


@dataclass(frozen=True, eq=False)
class _Fitter:
    """What both stages need to fit from a start: the logs (and stacked for stage 1),
    the nominal rig, the pressure model and the settings."""

    preps: Sequence[Prepared]
    st: Stacked
    rig: Rig
    model: PressureModel
    settings: IdentifySettings

    def candidate(self, s1: Stage1Result) -> Candidate:
        """Stage 2 from ``s1``."""
        s2 = output_error(self.preps, self.rig, s1, self.model, self.settings.output_error)
        return Candidate(s1=s1, s2=s2, flat=flat_start_valves(s1, s2, self.rig,
                                                              self.settings))

    def from_deadbands(self, dbs: Sequence[float]) -> Candidate:
        """Both stages, stage 1 with its tables fitted for the deadbands ``dbs`` (V)."""
        return self.candidate(equation_error(self.st, self.rig, self.settings.equation_error,
                                             dbs))


def _joint_fit_start(f: _Fitter, best: Candidate
                     ) -> tuple[Sequence[float], Sequence[float]] | None:
    """The deadbands before and at the joint-fit start, or None if it moves none."""
    s1 = best.s1
    prob = Problem(f.st, f.rig, s1.weights, f.settings.equation_error)
    moved = joint_check(prob, s1.deadbands_searched, s1.free.valves)
    return None if moved is None else (s1.deadbands_searched, moved)


def _flat_start(f: _Fitter, best: Candidate
                ) -> tuple[Sequence[float], Sequence[float]] | None:
    """The deadbands before and at the flat-start start (stage 2's deadband a grid step
    higher on each valve whose table starts flat), or None if none does."""
    if not best.flat:
        return None
    dbs2 = best.s2.params.deadbands
    before = [dbs2[i] if i in best.flat else d for i, d in enumerate(best.s1.params.deadbands)]
    start = [dbs2[i] + f.rig.valves[i].opening_grid[1] if i in best.flat else d
             for i, d in enumerate(best.s1.params.deadbands)]
    return before, start


def best_fit(preps: Sequence[Prepared], st: Stacked, rig: Rig, s1: Stage1Result,
             model: PressureModel, settings: IdentifySettings
             ) -> tuple[Candidate, tuple[Refit, ...]]:
    """Both stages from every start of the module docstring; the candidate kept.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs.
    st : Stacked
        The same logs stacked for stage 1.
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        Stage 1's result (its search's deadbands: the first start).
    model : PressureModel
        The pressure model.
    settings : IdentifySettings
        The settings of both stages.

    Returns
    -------
    Candidate
        The fit kept (:func:`better`).
    tuple of Refit
        What was tried after the first start, in order (empty if nothing was).
    """
    f = _Fitter(preps=preps, st=st, rig=rig, model=model, settings=settings)
    best = f.candidate(s1)
    refits = []
    tried = ((JOINT_FIT, _joint_fit_start, settings.starts.joint_fit),
             (FLAT_START, _flat_start, settings.starts.flat_start))
    for kind, make in ((k, m) for k, m, on in tried if on):
        start = make(f, best)
        if start is None:
            continue
        before, dbs = start
        cand = f.from_deadbands(dbs)
        kept = better(cand, best)
        moved = [i for i in range(5) if abs(dbs[i] - before[i]) > 1e-9]
        refits.append(Refit(kind=kind, valves=tuple(moved),
                            db_before=tuple(before[i] for i in moved),
                            db_start=tuple(dbs[i] for i in moved), rms_before=best.s2.rms,
                            rms_after=cand.s2.rms, kept=kept))
        if kept:
            best = cand
    return best, tuple(refits)

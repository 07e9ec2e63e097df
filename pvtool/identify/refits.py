"""Stage 2 from other stage-1 starts: the deadbands scored against stage 1's joint fit, and
a table that ends with a flat start.

Stage 2 (:mod:`~pvtool.identify.output_error`) refines stage 1 locally (deadbands within
:data:`~pvtool.identify.shooting.DB_BOUND` V), so a stage-1 deadband that is off by more
stays off. :func:`checked_stage2` runs stage 2 and then, where there is another start,
stage 2 again from it, and keeps the fit with the lower mean squared residual of P1 and
P2 (the two fits' shooting windows may differ a little, as their free sets do), except
that a flat start is not kept against a refit whose table rises from its deadband:

* **Joint fit** (:func:`~pvtool.identify.polish.polished_deadbands`): stage 1's
  deadbands moved to where its joint fit's residual is lower. Stage 1's tables are fitted
  for them without its search (:func:`~pvtool.identify.equation_error.equation_error`
  with ``deadbands``).
* **Flat start**: a table whose first segment is nearly flat (``K[j] < FIRST_SEGMENT_MIN
  K[j+1]`` near the deadband, :func:`~pvtool.identify.knots.valid_start`) is nearly the
  same flow map as the table one grid step higher with the deadband there. Stage 1
  rejects such candidates in its search; stage 2's Gauss-Newton can still end in one,
  from a stage-1 deadband that was already low (coverage benchmark, seeds 1000 and 1006:
  v5 at 1.74-1.75 V with K(0.5 V) about 0, truth 2.25 V). For each valve with an
  estimated deadband that ends so, both stages are fitted again with that deadband one
  grid step higher. Such a table is not admissible (the deadband is the command below
  which the valve is closed, and this valve stays closed a grid step above it; stage 1's
  search rejects it for that reason), so the refit is kept unless its table starts flat
  too, even where its residual is a little higher. With the 12-knot grid a linear table
  fits about as well a grid step (0.25 V) lower with a flat first segment: coverage
  benchmark at 50 s, seeds 1002 and 1009, v3 at 1.85 V for 2.10 V, the refit from 2.10 V
  2 % higher in residual RMS.

What was tried is returned as :class:`Refit`, which the identification prints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.identify.continuity import Stacked, stack
from pvtool.identify.equation_error import Stage1Result, equation_error
from pvtool.identify.knots import valid_start
from pvtool.identify.output_error import Stage2Result, output_error
from pvtool.identify.polish import polished_deadbands
from pvtool.identify.preprocess import Prepared
from pvtool.identify.pressure_model import Layout, PressureModel
from pvtool.model.params import VALVE_NAMES, Rig

#: Kinds of :class:`Refit`.
JOINT_FIT, FLAT_START = "joint fit", "flat start"


@dataclass(frozen=True)
class Refit:
    """Stage 2 fitted again from other stage-1 deadbands: why (:data:`JOINT_FIT` or
    :data:`FLAT_START`), the valves moved (0..4), their deadbands before and at the
    refit's start (V), the residual RMS of P1, P2 before and after (Pa), and whether the
    refit was kept (its mean squared residual lower)."""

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
        if not self.kept:
            verdict = "not lower: first fit kept"
        elif _mean_square(b) < _mean_square(a):
            verdict = "refit kept"
        else:
            verdict = "refit kept: its table rises from its deadband, the first fit's did not"
        return (f"{names}: {why}; refitted from {moves}: residual RMS "
                f"P1 {a[0]:.0f} -> {b[0]:.0f} Pa, P2 {a[1]:.0f} -> {b[1]:.0f} Pa, {verdict}")


def flat_start_valves(s1: Stage1Result, p: np.ndarray, layout: Layout, rig: Rig
                      ) -> list[int]:
    """The valves whose deadband stage 1 estimated and whose table in ``p`` starts flat."""
    _, _, K = layout.unpack(p)
    return [i for i, v in enumerate(rig.valves)
            if s1.deadband_estimated(i) and not valid_start(K[i], v.opening_grid)]


def _mean_square(rms: tuple[float, float]) -> float:
    """The mean squared residual of P1 and P2 (Pa^2) from their RMS values ``rms``."""
    return float(rms[0] ** 2 + rms[1] ** 2)


def _try(preps: Sequence[Prepared], st: Stacked, rig: Rig, model: PressureModel, fit: tuple,
         kind: str, before: Sequence[float], dbs: Sequence[float]) -> tuple[tuple, Refit]:
    """Both stages from the deadbands ``dbs`` against the current ``fit`` (s1, s2), ``st``
    the logs stacked for stage 1: the fit kept and the record (a :data:`FLAT_START` refit
    is kept unless it is higher and starts flat on a moved valve too)."""
    s1b = equation_error(st, rig, dbs)
    s2b, _ = output_error(preps, rig, s1b, model)
    moved = [i for i in range(5) if abs(dbs[i] - before[i]) > 1e-9]
    kept = _mean_square(s2b.rms) < _mean_square(fit[1].rms)
    if kind == FLAT_START and not kept:
        kept = not set(moved) & set(flat_start_valves(s1b, s2b.p, model.layout, rig))
    refit = Refit(kind=kind, valves=tuple(moved), db_before=tuple(before[i] for i in moved),
                  db_start=tuple(dbs[i] for i in moved), rms_before=fit[1].rms,
                  rms_after=s2b.rms, kept=kept)
    return ((s1b, s2b) if kept else fit), refit


def checked_stage2(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result,
                   model: PressureModel
                   ) -> tuple[Stage1Result, Stage2Result, tuple[Refit, ...]]:
    """Stage 2, and stage 2 again from the other starts of the module docstring.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs.
    rig : Rig
        The nominal rig.
    s1 : Stage1Result
        Stage 1's result.
    model : PressureModel
        The pressure model.

    Returns
    -------
    Stage1Result, Stage2Result
        The results kept (stage 1's refitted one with a refit kept).
    tuple of Refit
        What was tried, in order (empty if nothing was).
    """
    fit = (s1, output_error(preps, rig, s1, model)[0])
    refits = []
    st = stack(preps, rig)
    polished = polished_deadbands(st, rig, s1)
    if polished is not None:
        fit, r = _try(preps, st, rig, model, fit, JOINT_FIT,
                      s1.deadbands_searched or s1.deadbands, polished)
        refits.append(r)
    bad = flat_start_valves(fit[0], fit[1].p, model.layout, rig)
    if bad:
        _, dbs2, _ = model.layout.unpack(fit[1].p)
        start = [dbs2[i] + rig.valves[i].opening_grid[1] if i in bad else d
                 for i, d in enumerate(fit[0].deadbands)]
        before = [dbs2[i] if i in bad else d for i, d in enumerate(fit[0].deadbands)]
        fit, r = _try(preps, st, rig, model, fit, FLAT_START, before, start)
        refits.append(r)
    return fit[0], fit[1], tuple(refits)

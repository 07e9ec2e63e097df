"""Stage 2's check of the tables' start: a flat first segment means a deadband a grid
step low.

A table whose first segment is nearly flat (``K[j] < FIRST_SEGMENT_MIN K[j+1]`` near the
deadband, :func:`~pvtool.identify.knots.valid_start`) is nearly the same flow map as the
table one grid step higher with the deadband there. Stage 1 rejects such candidates in
its deadband search; stage 2's Gauss-Newton can still end in one, from a stage-1
deadband that was already low (synthetic logs of the coverage benchmark, seeds 1000 and
1006: v5 at 1.74-1.75 V with K(0.5 V) about 0, truth 2.25 V). :func:`checked_stage2`
runs stage 2 and, for each valve with an estimated deadband that ends so, fits both
stages again with that deadband one grid step higher (stage 1's tables fitted for the
new deadbands without its search, :func:`~pvtool.identify.equation_error.equation_error`
with ``deadbands``), and keeps the refit if its mean squared residual is lower. What was
done is returned as :class:`Refit`, which the identification prints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.identify.continuity import stack
from pvtool.identify.equation_error import Stage1Result, equation_error
from pvtool.identify.knots import valid_start
from pvtool.identify.output_error import Stage2Result, output_error
from pvtool.identify.preprocess import Prepared
from pvtool.identify.pressure_model import Layout, PressureModel
from pvtool.model.params import VALVE_NAMES, Rig


@dataclass(frozen=True)
class Refit:
    """A refit from deadbands one grid step higher: the valves (0..4), their deadbands
    before and at the refit's start (V), the residual RMS of P1, P2 before and after
    (Pa), and whether the refit was kept (its mean squared residual lower)."""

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
        a, b = self.rms_before, self.rms_after
        return (f"{names}: stage 2 ended with a flat first table segment (nearly the same map "
                f"with the deadband a grid step higher); refitted from {moves}: residual RMS "
                f"P1 {a[0]:.0f} -> {b[0]:.0f} Pa, P2 {a[1]:.0f} -> {b[1]:.0f} Pa, "
                + ("refit kept" if self.kept else "not lower: first fit kept"))


def flat_start_valves(s1: Stage1Result, p: np.ndarray, layout: Layout, rig: Rig
                      ) -> list[int]:
    """The valves whose deadband stage 1 estimated and whose table in ``p`` starts flat."""
    _, _, K = layout.unpack(p)
    return [i for i, v in enumerate(rig.valves)
            if s1.deadband_estimated(i) and not valid_start(K[i], v.opening_grid)]


def _mean_square(s2: Stage2Result) -> float:
    return float(s2.rms[0] ** 2 + s2.rms[1] ** 2)


def checked_stage2(preps: Sequence[Prepared], rig: Rig, s1: Stage1Result,
                   model: PressureModel) -> tuple[Stage1Result, Stage2Result, Refit | None]:
    """Stage 2, refitted where a table ends with a flat start (module docstring).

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
        The results kept (stage 1's refitted one with the refit).
    Refit or None
        What was refitted, None if no table started flat.
    """
    s2, _ = output_error(preps, rig, s1, model)
    bad = flat_start_valves(s1, s2.p, model.layout, rig)
    if not bad:
        return s1, s2, None
    _, dbs2, _ = model.layout.unpack(s2.p)
    dbs = list(s1.deadbands)
    for i in bad:
        dbs[i] = dbs2[i] + rig.valves[i].opening_grid[1]
    s1b = equation_error(stack(preps, rig), rig, dbs)
    s2b, _ = output_error(preps, rig, s1b, model)
    kept = _mean_square(s2b) < _mean_square(s2)
    refit = Refit(valves=tuple(bad), db_before=tuple(dbs2[i] for i in bad),
                  db_start=tuple(dbs[i] for i in bad), rms_before=s2.rms, rms_after=s2b.rms,
                  kept=kept)
    return (s1b, s2b, refit) if kept else (s1, s2, refit)

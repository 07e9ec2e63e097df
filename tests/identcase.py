"""Shared pieces of the identification-summary tests (imported by them; tests/ is on the
path through its conftest.py): a summary with values stage 2 kept from stage 1."""

from __future__ import annotations

import math

from pvtool.identify.parameters import ESTIMATED, FROM_STAGE1, NOMINAL, Estimate, ci95
from pvtool.identify.results.summary import IdentificationSummary, ValveSummary
from pvtool.model.params import VALVE_NAMES, Rig

SD_NOMINAL = 1.0 / math.sqrt(12.0)


def kept_summary(rig: Rig) -> IdentificationSummary:
    """A summary of ``rig`` with, on every valve, the second-highest knot kept from stage
    1 (SE 2e-9), the top knot not identified and, on v2, the deadband left nominal."""
    valves = {}
    for i, (name, v) in enumerate(zip(VALVE_NAMES, rig.valves, strict=True)):
        n = len(v.opening_grid)
        st = tuple([ESTIMATED] * (n - 2) + [FROM_STAGE1, None])
        se = tuple([0.0] + [1e-9] * (n - 3) + [2e-9, None])
        cis = [None] + [ci95(k, e) for k, e in zip(v.K[1:], se[1:], strict=True)]
        db = (Estimate(v.deadband, SD_NOMINAL, v.deadband, False, NOMINAL,
                       ci95(v.deadband, SD_NOMINAL)) if i == 1
              else Estimate(v.deadband + 0.1, 0.01, v.deadband, True, ESTIMATED,
                            ci95(v.deadband + 0.1, 0.01)))
        valves[name] = ValveSummary(
            identified=True, deadband=db, opening_grid=tuple(v.opening_grid), K=tuple(v.K),
            K_stderr=se, K_nominal=tuple(v.K), knot_identified=tuple([True] * (n - 1) + [False]),
            knot_samples=tuple(range(n)), K_status=st,
            K_ci95_low=tuple(c and c[0] for c in cis), K_ci95_high=tuple(c and c[1] for c in cis))
    return IdentificationSummary(
        pvtool_version="test", inputs=(),
        beta=Estimate(8.3e8, 4e5, 8e8, True, ESTIMATED, ci95(8.3e8, 4e5)), valves=valves)

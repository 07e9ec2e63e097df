"""Metrics stored in metrics.json against the ones recomputed from the run CSVs: the
report uses the CSVs and names the stored figures that differ."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from pvtool.sim.metrics import RunMetrics

#: Relative tolerance when comparing metrics.json numbers with recomputed ones.
STORED_RTOL = 1e-6
#: Looser tolerance for metrics over time windows after mode changes: a sample on a
#: window boundary can fall in or out after the CSV's 10-digit rounding of ``t``.
WINDOW_RTOL = 0.05


def stored_metrics(stored: Any) -> RunMetrics | None:
    """The metrics a metrics.json entry stores (any missing one None), or None."""
    if not isinstance(stored, dict):
        return None
    return RunMetrics.from_dict({f.name: stored.get(f.name) for f in fields(RunMetrics)})


def compare_stored(stored: RunMetrics | None, fresh: RunMetrics) -> list[str]:
    """Names of the stored metrics that differ from the recomputed ones (a metric missing
    on either side is not compared)."""
    if stored is None:
        return []
    diff = []
    for f in fields(RunMetrics):
        v, s = getattr(fresh, f.name), getattr(stored, f.name)
        rtol = WINDOW_RTOL if f.name.endswith("_after_switch") else STORED_RTOL
        if v is None:
            continue
        if isinstance(v, dict):
            if isinstance(s, dict) and any(
                    not _close(s.get(m), x, rtol) for m, x in v.items()):
                diff.append(f.name)
        elif isinstance(v, tuple) and s:  # the energy phases (not in older files)
            if _phases_differ(s, v, rtol):
                diff.append(f.name)
        elif s is not None and not _close(s, v, rtol, _atol(f.name, fresh)):
            diff.append(f.name)
    return diff


def _atol(name: str, fresh: RunMetrics) -> float:
    """Absolute tolerance of a metric: the final hold's supply energy is the difference
    of two large cumulative values rounded in the CSV, so within ``STORED_RTOL`` of the
    run's supply energy; the others 1e-9."""
    if name == "E_supply_final_hold":
        return STORED_RTOL * abs(fresh.E_supply) + 1e-9
    return 1e-9


def _close(a: Any, b: float, rtol: float, atol: float = 1e-9) -> bool:
    if isinstance(a, bool) or not isinstance(a, int | float):
        return False
    return math.isclose(float(a), float(b), rel_tol=rtol, abs_tol=atol)


def _phases_differ(stored: tuple, fresh: tuple, rtol: float) -> bool:
    """Whether stored energy phases differ from recomputed ones: each term within
    ``rtol`` of itself or of the largest term of its kind over the phases (a phase's
    near-zero term is the difference of two large cumulative values, rounded in the
    CSV)."""
    old = {p.phase: p.to_dict() for p in stored}
    if any(p.phase not in old for p in fresh):
        return True
    for k in fresh[0].to_dict():
        if k == "phase":
            continue
        scale = max(abs(p.to_dict()[k]) for p in fresh)
        if any(not _close(old[p.phase].get(k), p.to_dict()[k], rtol, rtol * scale + 1e-12)
               for p in fresh):
            return True
    return False

"""Energy floors in the report (``pvtool report --floor floor.json``): how far each
controller's supply energy is above its scenario's floor (the files:
:mod:`pvtool.report.floorfile`).

A floor is matched to the report's scenario of the same key (``fast_25kg``; the floor is
defined for the constant supply only). The floor compared is ``E_resim``, the floor's
schedule re-simulated with the engine and counted as every run's ``E_supply`` is.
"""

from __future__ import annotations

from pvtool.report.build import RunMatrix
from pvtool.report.floorfile import FloorFile, shown_floors
from pvtool.report.style import controller_label
from pvtool.report.tables import Table, metric_text


def floor_table(floors: tuple[FloorFile, ...], matrix: RunMatrix) -> Table:
    """Per scenario with a floor: the floor (kJ), its tracking and IPOPT's end, each
    controller's supply energy (kJ) and how many % above the floor it is (no rows when
    no floor matches a scenario)."""
    shown, _ = shown_floors(floors, {sc.key for sc in matrix.scenarios}, matrix.model_sha256)
    by_key = {f.scenario: f for f in shown}
    cols = ["scenario", "floor (kJ)", "floor tracking (mrad)", "IPOPT"]
    for c in matrix.controllers:
        cols.append(f"{controller_label(c)}: kJ, % above floor")
    rows = []
    for sc in matrix.scenarios:
        f = by_key.get(sc.key)
        if f is None:
            continue
        track = metric_text(f.max_error_resim, 1e3)
        if not f.valid:
            track += f" (over {f.tolerance * 1e3:g}: not a floor)"
        cells = [sc.short, metric_text(f.E_resim, 1e-3), track,
                 f"{f.status}, {f.iterations} it"]
        for c in matrix.controllers:
            E = sc.runs[c].metrics.E_supply
            cells.append(f"{metric_text(E, 1e-3)}, {(E / f.E_resim - 1.0) * 100:+.1f} %"
                         if f.valid else f"{metric_text(E, 1e-3)} (no floor to compare)")
        rows.append(tuple(cells))
    return Table(key="floor", title="Supply energy above the energy floor",
                 columns=tuple(cols), rows=tuple(rows),
                 note="Floor: the least supply energy IPOPT found for a command schedule "
                      "of the five-cartridge valve that tracks the same move within the "
                      "tolerance (pvtool floor, constant supply), re-simulated with the "
                      "engine. IPOPT's optimum is local and it may stop at its iteration "
                      "limit: the floor is an upper bound of the true minimum, so the "
                      "true margin above the best possible is at least the one shown. "
                      "100 (E - E_floor) / E_floor.")

"""The energy floors of a report (``pvtool report --floor floor.json``): how far each
controller's supply energy lies above the least energy IPOPT found for the same move
(``pvtool floor``, :mod:`pvtool.sim.floor`).

The floor is a local optimum, often one IPOPT stopped at its iteration limit: an upper
bound of the true minimum. A controller X % above it is therefore at least X % above the
best any schedule of the valve could do. A floor whose re-simulation does not track within
its tolerance is not a floor; the table says so instead of a percentage.
"""

from __future__ import annotations

from pvtool.report.build import RunMatrix
from pvtool.report.floorfile import FloorRecord
from pvtool.report.style import controller_label
from pvtool.report.tables import DASH, Table, metric_text


def floor_table(matrix: RunMatrix, floors: tuple[FloorRecord, ...]) -> Table | None:
    """Per scenario with a floor: the floor (kJ), its re-simulated tracking error (mrad),
    IPOPT's end, and each controller's supply energy (kJ) and how far above the floor it
    lies (%); None without a floor for any of the matrix's scenarios (``floors`` as
    :func:`~pvtool.report.floorfile.usable_floors` keeps them)."""
    by_key = {sc.key: sc for sc in matrix.scenarios}
    shown = [f for f in floors if f.scenario in by_key]
    if not shown:
        return None
    controllers = matrix.controllers
    cols = ["scenario", "floor (kJ)", "floor's max |z1| (mrad)", "IPOPT",
            *(f"{controller_label(c)}: kJ (above the floor)" for c in controllers)]
    rows = []
    for f in shown:
        sc = by_key[f.scenario]
        cells = [sc.short, metric_text(f.E_floor, 1e-3), metric_text(f.max_error, 1e3),
                 f"{f.status}, {f.iterations} it."]
        for c in controllers:
            E = sc.runs[c].metrics.E_supply if c in sc.runs else None
            if E is None:
                cells.append(DASH)
            elif not f.valid:
                cells.append(f"{metric_text(E, 1e-3)} (not a floor: it tracks within "
                             f"{f.max_error * 1e3:.3g} mrad, not {f.tolerance * 1e3:.3g})")
            else:
                cells.append(f"{metric_text(E, 1e-3)} "
                             f"({100.0 * (E - f.E_floor) / f.E_floor:+.1f} %)")
        rows.append(tuple(cells))
    return Table(key="energy-floor", title="Supply energy above the energy floor",
                 columns=tuple(cols), rows=tuple(rows),
                 note="Floor: the least supply energy IPOPT found for a command schedule of "
                      "the programmable valve that moves the boom along the same "
                      "trajectory within the tolerance (pvtool floor), re-simulated with "
                      "the engine. It is a local optimum, an upper bound of the true "
                      "minimum: a controller X % above it is at least X % above the best "
                      "possible (a negative figure: the controller used less than IPOPT's "
                      "schedule, which is then no floor). 100 (E - E_floor) / E_floor, "
                      "constant supply.")

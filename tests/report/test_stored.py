"""Stored metrics against recomputed ones: the final hold's supply energy, a difference of
two large cumulative values rounded in the CSV, is compared on the scale of the run's
supply energy."""

from __future__ import annotations

from dataclasses import replace

from pvtool.report.stored import compare_stored
from pvtool.sim.energy import PhaseEnergy
from pvtool.sim.metrics import RunMetrics

#: The whole run's energy terms (J) as the metrics of a real run carry them.
RUN = PhaseEnergy("run", 10.0, 2e4, 1e4, 1e3, 1e3, 3e3, 0.0, 3e3, 3e3, 0.0, 10.0, 0.0, 0.0)


def _metrics(**kw) -> RunMetrics:
    base = {"duration": 10.0, "max_P1": 1e6, "max_P2": 1e6, "E_supply": 2e4,
            "E_ls_anticipated": 1e4, "W_mech": 1e3, "E_thr": 1e4, "E_compw": 10.0,
            "energy_balance_error": 1e-6, "max_Pp": 7e6, "E_supply_final_hold": 0.2,
            "n_short_modes": 3, "energy_phases": (RUN,)}
    return RunMetrics(**{**base, **kw})


def test_final_hold_energy_within_the_run_s_rounding() -> None:
    fresh = _metrics()
    assert compare_stored(replace(fresh, E_supply_final_hold=0.2 + 1e-4), fresh) == []
    assert compare_stored(replace(fresh, E_supply_final_hold=0.25), fresh) == \
        ["E_supply_final_hold"]
    assert compare_stored(replace(fresh, n_short_modes=4), fresh) == ["n_short_modes"]

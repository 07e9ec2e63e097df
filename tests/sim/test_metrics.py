"""Run metrics: the error after mode changes counts switches into tracking modes only;
short modes, the final hold's supply energy and the estimates' swings between their
bounds on frames whose answer is known by construction; the frame columns a sweep keeps
give the same metrics as the whole frame."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pvtool.control.trajectory import PRESETS
from pvtool.sim.metrics import (
    FRAME_COLUMNS,
    MODE_NAMES,
    TRACKING_MODES,
    RunMetrics,
    bound_crossings,
    run_metrics,
)
from pvtool.sim.scenario import Scenario, estimate_bounds_of, run_scenario


def _frame(modes: list[tuple[float, str]], spikes: dict[float, float],
           t_end: float = 4.0) -> pd.DataFrame:
    """1 ms rows; ``modes``: (start time s, mode name); ``spikes``: |z1| (rad) at times."""
    t = np.arange(int(round(t_end / 1e-3))) * 1e-3
    ids = np.zeros(len(t))
    for t0, name in modes:
        ids[t >= t0 - 1e-12] = MODE_NAMES.index(name) + 1
    z1 = np.full(len(t), 1e-5)
    for ts, v in spikes.items():
        z1[int(round(ts / 1e-3))] = v
    zeros = np.zeros(len(t))
    energy = {k: zeros for k in ("E_supply", "E_ls_anticipated", "W_mech", "E_thr1", "E_thr2",
                                 "E_thr3", "E_thr4", "E_thr5", "E_thr_check", "E_compw",
                                 "E_pot", "Qv3")}
    return pd.DataFrame({"t": t, "mode": ids, "z1": z1, "P1": zeros + 1e6, "P2": zeros + 2e5,
                         "Pp": zeros + 6.9e6, **energy})


def test_only_switches_into_tracking_modes_open_a_window() -> None:
    # T1 from 0, parked in R3 at 1 s (a spike 0.1 s later must not count), T3 at 2 s
    # (its spike at 2.2 s counts), T3 -> T5 at 3 s (a switch between tracking modes)
    f = _frame([(0.0, "R3"), (0.5, "T1"), (1.0, "R3"), (2.0, "T3"), (3.0, "T5")],
               {1.1: 5e-3, 2.2: 2e-3, 3.25: 1e-3, 3.5: 4e-3})
    m = run_metrics(f)
    assert m.n_switches == 4  # every change is still counted
    assert m.max_abs_z1_after_switch == pytest.approx(2e-3)  # not the 5e-3 in R3
    # windows: [0.5, 0.8), [2.0, 2.3), [3.0, 3.3) -> 900 rows, two spikes in them
    expect = np.sqrt((2e-3**2 + 1e-3**2 + 898 * 1e-10) / 900)
    assert m.rms_z1_after_switch == pytest.approx(expect, rel=1e-9)
    assert m.max_abs_z1 == pytest.approx(5e-3)


def test_a_run_without_switches_into_tracking_has_zero_after_switch_error() -> None:
    f = _frame([(0.0, "R3"), (1.0, "R1"), (2.0, "R2")], {1.1: 5e-3})
    m = run_metrics(f)
    assert m.n_switches == 2 and m.max_abs_z1_after_switch == 0.0


def test_metadata_says_what_is_counted() -> None:
    doc = RunMetrics.__dataclass_fields__["max_abs_z1_after_switch"].metadata["doc"]
    assert "tracking mode" in doc and "R1-R3" in doc and "0.3 s" in doc
    assert TRACKING_MODES == ("T1", "T2", "T3", "T4", "T5", "T6")


def test_offside_deviation_only_for_the_programmable_valve() -> None:
    # T1 (off-side P2 = 200 kPa, at P0) then T5 (off-side P1 = 1 MPa, 800 kPa off P0)
    f = _frame([(0.0, "T1"), (3.0, "T5")], {})
    m = run_metrics(f)
    assert m.offside_dev_max == pytest.approx(8e5)
    assert m.offside_dev_rms == pytest.approx(np.sqrt(0.25) * 8e5, rel=1e-3)
    # a spool valve (column xs) labels its direction T1/T4 but regulates no off-side
    f["xs"] = 0.0
    m = run_metrics(f)
    assert m.offside_dev_max is None and m.offside_dev_rms is None


@pytest.mark.parametrize("controller", ["offside", "conventional-matched"])
def test_the_frame_columns_give_the_metrics_of_the_whole_frame(rig, controller) -> None:
    # a sweep keeps only FRAME_COLUMNS of each run (pvtool.sweep.run); nothing run_metrics
    # reads may be missing from them
    sc = Scenario(rig, PRESETS["fast"], payload=25.0, controller=controller)
    full = run_scenario(sc).frame
    cols = [c for c in full.columns if c in FRAME_COLUMNS]
    assert len(cols) < 0.4 * len(full.columns)  # a sweep keeps a small part
    bounds = estimate_bounds_of(sc)
    assert run_metrics(full[cols], bounds=bounds).to_dict() == \
        run_metrics(full, bounds=bounds).to_dict()
    assert run_metrics(full[cols], bounds=bounds).estimate_swing_counts.keys() == \
        bounds.keys()
    if controller != "offside":
        # the spool loop amplifies rounding differences between builds (docs/sweeps.md,
        # "Results"), so its column engine is compared nowhere (and not compiled here)
        return
    # the engine built for these columns (it computes no others) gives the same metrics
    # to rounding (its smaller C code fuses multiply-adds differently)
    kept = run_scenario(sc, columns=FRAME_COLUMNS).columns
    assert list(kept) == cols
    a, b = _numbers(run_metrics(kept).to_dict()), _numbers(run_metrics(full).to_dict())
    assert a.keys() == b.keys()
    for k, v in b.items():
        assert a[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


def _numbers(d, prefix: str = "") -> dict[str, float]:
    """The numbers of a nested metrics.json object, by dotted path."""
    items = enumerate(d) if isinstance(d, list) else d.items()
    out: dict[str, float] = {}
    for k, v in items:
        if isinstance(v, dict | list):
            out.update(_numbers(v, f"{prefix}{k}."))
        elif not isinstance(v, str):
            out[f"{prefix}{k}"] = v
    return out


def test_without_phases_only_the_phases_are_left_out() -> None:
    """``phases=False`` (a sweep's): the same metrics, energy_phases the whole run's
    terms only (the frame has raise, hold and lower rows, so the full call has four)."""
    f = _frame([(0.0, "T1"), (1.5, "R1"), (2.5, "T4")], {0.2: 3e-3, 1.7: 2e-3})
    f["qd_d"] = np.where(f.t < 1.5, 0.1, np.where(f.t < 2.5, 0.0, -0.1))
    rng = np.random.default_rng(4)
    for k in ("E_supply", "W_mech", "E_thr2", "E_thr5", "E_pot", "Qv3"):
        f[k] = np.cumsum(rng.random(len(f)))
    full, run_only = run_metrics(f), run_metrics(f, phases=False)
    assert [p.phase for p in full.energy_phases] == ["run", "raise", "hold", "lower"]
    assert run_only.energy_phases == full.energy_phases[:1]
    assert run_only == RunMetrics(**{**full.__dict__, "energy_phases": full.energy_phases[:1]})


def test_short_modes_are_intervals_entered_and_left_within_10_ms() -> None:
    # R1 for 3 ms at the start (not entered in the run), T1; R1 for 5 ms at 1 s (short);
    # T3 for exactly 10 ms at 2 s (not shorter), T4; T5 for 9 ms at 2.5 s (short), T4;
    # R3 for the last 4 ms (not left in the run)
    f = _frame([(0.0, "R1"), (0.003, "T1"), (1.0, "R1"), (1.005, "T1"), (2.0, "T3"),
                (2.010, "T4"), (2.5, "T5"), (2.509, "T4"), (3.996, "R3")], {})
    m = run_metrics(f)
    assert m.n_switches == 8
    assert m.n_short_modes == 2
    assert run_metrics(f, short_mode=0.0105).n_short_modes == 3  # the 10 ms T3 as well
    assert run_metrics(f, short_mode=0.004).n_short_modes == 0


def test_final_hold_energy_is_the_supply_energy_of_the_last_second() -> None:
    # 5 W until 2.5 s, then 0.2 W: the last second (t_last - 1 s .. t_last, t_last =
    # 3.999 s) draws 0.2 J, the last two 0.501 s x 5 W + 1.499 s x 0.2 W
    f = _frame([(0.0, "T1"), (2.5, "R1")], {})
    power = np.where(f.t < 2.5, 5.0, 0.2)
    f["E_supply"] = np.concatenate([[0.0], np.cumsum(power[:-1] * 1e-3)])
    m = run_metrics(f)
    assert m.E_supply_final_hold == pytest.approx(0.2, rel=1e-9)
    assert run_metrics(f, final_hold=2.0).E_supply_final_hold == pytest.approx(
        0.501 * 5.0 + 1.499 * 0.2, rel=1e-9)
    assert run_metrics(f[f.t < 0.9]).E_supply_final_hold is None  # shorter than the hold


def test_bound_crossings_count_swings_across_the_box() -> None:
    lo, hi = 2.0, 12.0  # width 10: the bands are 2.0..2.2 and 11.8..12.0
    assert bound_crossings(np.array([7.0, 2.1, 7.0, 2.0, 11.9, 7.0, 11.8, 2.19, 7.0]),
                           lo, hi) == 2  # lo, lo, hi, hi, lo
    assert bound_crossings(np.array([2.21, 11.79, 2.21, 11.79]), lo, hi) == 0  # never at
    assert bound_crossings(np.array([2.21, 11.79, 2.21, 11.79]), lo, hi, band=0.05) == 3
    assert bound_crossings(np.array([12.0, 2.0, 12.0]), 5.0, 5.0) == 0  # no box


def test_estimate_swings_are_the_largest_count_and_name_their_estimate() -> None:
    f = _frame([(0.0, "T1")], {})
    n = len(f)
    f["th1"] = np.where(np.arange(n) < n // 3, 0.1, np.where(np.arange(n) < 2 * n // 3,
                                                               0.9, 0.1))  # lo, hi, lo
    f["thp1"] = np.linspace(1e8, 2e9, n)  # lo to hi once
    f["th4"] = np.full(n, 1e9)  # in the middle: none
    bounds = {"th1": (0.1, 0.9), "thp1": (1e8, 2e9), "th4": (2e8, 2e9), "th5": (-1.0, 1.0)}
    m = run_metrics(f, bounds=bounds)
    assert m.estimate_swings == 2 and m.estimate_swings_of == "th1"
    assert m.estimate_swing_counts == {"th1": 2, "thp1": 1, "th4": 0}  # no th5 column
    assert m.to_dict()["estimate_swing_counts"] == m.estimate_swing_counts
    none = run_metrics(f)
    assert none.estimate_swings is None and none.estimate_swings_of is None
    quiet = run_metrics(f, bounds={"th4": (2e8, 2e9)})
    assert quiet.estimate_swings == 0 and quiet.estimate_swings_of is None

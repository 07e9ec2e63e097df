"""The acceptance bounds of the robustness corners: strict and inclusive limits, figures
that do not apply, failed runs."""

from __future__ import annotations

import numpy as np

from pvtool.sweep.acceptance import ACCEPTANCE, Bound, meets_all
from pvtool.sweep.run import METRICS


def test_strict_and_inclusive_bounds_and_figures_that_do_not_apply():
    below = Bound("max_abs_z1", 0.01, True, "max |z1|", "mrad", 1e3)
    at_most = Bound("n_switches", 15, False, "switches", "-")
    assert list(below.met(np.array([0.0099, 0.01, np.nan]))) == [True, False, True]
    assert list(at_most.met(np.array([15.0, 16.0]))) == [True, False]
    assert below.text == "< 10 mrad" and below.heading == "max |z1| (mrad; < 10)"
    assert at_most.text == "<= 15" and at_most.heading == "switches (<= 15)"


def test_the_bounds_are_the_acceptance_figures_on_sweep_columns():
    limits = {b.column: (b.limit, b.strict) for b in ACCEPTANCE}
    assert limits == {"max_abs_z1": (0.01, True), "offside_dev_rms": (50e3, True),
                      "offside_dev_max": (300e3, True), "n_switches": (15, False),
                      "n_short_modes": (2, False), "E_supply_final_hold": (1.0, True),
                      "estimate_swings": (2, False)}
    assert set(limits) <= set(METRICS)


def test_meets_all_needs_every_bound_and_a_run_that_ran():
    good = {"max_abs_z1": 0.005, "offside_dev_rms": 4e4, "offside_dev_max": 2e5,
            "n_switches": 15.0, "n_short_modes": 2.0, "E_supply_final_hold": 0.5,
            "estimate_swings": 2.0}
    rows = [good, {**good, "n_short_modes": 3.0}, {**good, "offside_dev_rms": np.nan,
                                                   "offside_dev_max": np.nan}, good]
    cols = {k: np.array([r[k] for r in rows]) for k in good}
    status = np.array(["ok", "ok", "ok", "failed"])
    assert list(meets_all(status, cols)) == [True, False, True, False]

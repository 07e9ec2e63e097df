"""Coordination on plants that differ from the controller's model (docs/control.md,
"Robust coordination"): the `offside` and `offside-regen` controllers keep data/rig.toml
as their model while the plant is one of the 16 corners of data/sweeps/corners.toml (each
cartridge's flow gain x0.85..1.15 and deadband -0.1..+0.1 V, the valves' bandwidth
x0.6..1.3, beta x0.7..1.3, Gc0 and Df x0.8..1.2, Coulomb friction 0..30 N m, each at an
end of its range in a two-level orthogonal array); slow and fast moves, 0 and 25 kg
unknown to the controller.

The bounds are the acceptance figures of the robust coordination: max |z1| < 10 mrad;
the off-side pressure's deviation from P0 while tracking RMS < 50 kPa and max < 300 kPa;
at most 15 mode switches per run and at most 2 modes held under 10 ms; under 1 J drawn
from the supply in the last second of the final hold; no estimate crossing from one
projection bound to the other more than twice. The figures are computed here from the
run's columns, not by the metrics module.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pvtool.control.estimates import estimate_bounds
from pvtool.control.modes import T1, T2, T3, T4, T5
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import get_trajectory
from pvtool.sim.scenario import Scenario, run_scenario
from pvtool.sweep.design import make_design
from pvtool.sweep.plant import perturbed_plant
from pvtool.sweep.spec import load_spec

SPEC = Path(__file__).resolve().parents[2] / "data" / "sweeps" / "corners.toml"


def swings(x, lo, hi):
    """Crossings of ``x`` from within 2 % of one bound to within 2 % of the other."""
    w = 0.02 * (hi - lo)
    side, n = 0, 0
    for s in np.where(x <= lo + w, -1, np.where(x >= hi - w, 1, 0)):
        if s and side and s != side:
            n += 1
        side = s or side
    return n


def figures(frame, sc, settings):
    """The acceptance figures of one run, from its columns."""
    t, mode = frame["t"].to_numpy(), frame["mode"].to_numpy().astype(int)
    dt = float(t[1] - t[0])
    z1 = frame["z1"].to_numpy()
    tracking = np.isin(mode, (T1, T2, T3, T4, T5))  # the off-side held at P0
    off = np.where(np.isin(mode, (T2, T5)), frame["P1"].to_numpy(), frame["P2"].to_numpy())
    dev = np.abs(off[tracking] - settings.regulator.P0)
    starts = np.flatnonzero(np.diff(mode)) + 1
    held = np.diff(np.r_[0, starts, len(mode)]) * dt
    E = frame["E_supply"].to_numpy()
    lo, hi, plo, phi = estimate_bounds(sc.model_rig, settings.arc)
    est = [swings(frame[f"th{i + 1}"].to_numpy(), float(lo[i]), float(hi[i]))
           for i in range(6)]
    est += [swings(frame[f"thp{i + 1}"].to_numpy(), float(plo[i]), float(phi[i]))
            for i in range(2)]
    return {"z1": float(np.abs(z1).max()), "rms": float(np.sqrt(np.mean(dev**2))),
            "max": float(dev.max()), "switches": len(starts),
            "short": int((held[1:-1] < 0.010 - 1e-9).sum()),
            "hold": float(E[-1] - E[np.searchsorted(t, t[-1] - 1.0)]),
            "swings": max(est), "Qs_end": float(abs(frame["Qs"].to_numpy()[-1])),
            "last_switch": float(t[starts[-1]]) if len(starts) else 0.0,
            "t_end": float(t[-1])}


@pytest.fixture(scope="module", params=("offside", "offside-regen"))
def corner_runs(rig, request):
    """The acceptance figures of every corner, move and payload for one controller."""
    settings = ControllerSettings()
    design = make_design(load_spec(SPEC))
    out = {}
    for i in range(design.n_sets):
        plant = perturbed_plant(rig, design.set_values(i))
        for move in ("slow", "fast"):
            for payload in (0.0, 25.0):
                sc = Scenario(model=rig, trajectory=get_trajectory(move), payload=payload,
                              plant=plant, settings=settings, controller=request.param)
                out[i, move, payload] = figures(run_scenario(sc).frame, sc, settings)
    return out


def _missed_with_regeneration(request, reason):
    """A bound the regenerative raise misses (``offside-regen``), with its measured figure
    and cause: a strict xfail for that controller only."""
    if request.node.callspec.params["corner_runs"] == "offside-regen":
        request.applymarker(pytest.mark.xfail(strict=True, reason=reason))


def _worst(runs, key, move=None):
    cases = [c for c in runs if move is None or c[1] == move]
    return max(runs[c][key] for c in cases)


def test_tracking_within_the_paper_bound(corner_runs):
    assert _worst(corner_runs, "z1") < 0.01


def test_holds_end_without_supply_flow(corner_runs):
    """No R1/R2/R3 limit cycle in the final hold: no mode switch in its last second, under
    1 J drawn in it and no supply flow at its end (1e-8 m^3/s = 0.6 mL/min)."""
    for case, f in corner_runs.items():
        assert f["last_switch"] < f["t_end"] - 1.0, case
        assert f["hold"] < 1.0, case
        assert f["Qs_end"] < 1.0e-8, case


def test_few_and_no_short_modes(corner_runs, request):
    _missed_with_regeneration(request, (
        "measured 26 mode switches (corner 6, fast, 0 kg; 9 of 64 runs over 15, none with "
        "a mode held under 10 ms): T1 and T6 alternate on the fast raise, whose load "
        "during the acceleration and at full speed is within the band of what the supply "
        "can carry on the head-minus-rod area"))
    assert _worst(corner_runs, "switches") <= 15
    assert _worst(corner_runs, "short") <= 2


def test_no_estimate_swings_between_its_bounds_on_the_fast_move(corner_runs):
    assert _worst(corner_runs, "swings", "fast") <= 2


def test_no_estimate_swings_between_its_bounds_on_the_slow_move(corner_runs):
    assert _worst(corner_runs, "swings", "slow") <= 2


def test_offside_pressure_on_the_slow_move(corner_runs, request):
    _missed_with_regeneration(request, (
        "measured RMS 577 kPa and max 5.8 MPa (corner 11, 25 kg; without payload RMS up "
        "to 68 kPa): where the heavier corners' load leaves T6 for T1 during the raise, "
        "T1 starts with the rod chamber at the head pressure, up to 5.8 MPa above P0, "
        "and drains it through v5 (the hold after T6 drains it before the lowering)"))
    assert _worst(corner_runs, "rms", "slow") < 5.0e4
    assert _worst(corner_runs, "max", "slow") < 3.0e5


@pytest.mark.xfail(strict=True, reason=(
    "measured RMS 269 kPa and max 794 kPa (corner 1, 0 kg; 10 of 32 fast runs meet the "
    "RMS bound, 21 the max): in T5, where the head is the off-side, v1 alone drains it, "
    "and its full opening passes 16.1 L/min at P0 (13.7 with its flow gain x0.85) while "
    "the fast lowering's head outflow is 23-30 L/min, so the head stays about 0.7 MPa "
    "above P0 while T5 lasts; on the corners with less boom gravity and no payload the "
    "load sign hovers at zero through the lowering and T3 and T5 alternate; offside-regen "
    "misses it too, for that reason and as on the slow move after T6"))
def test_offside_pressure_on_the_fast_move(corner_runs):
    assert _worst(corner_runs, "rms", "fast") < 5.0e4
    assert _worst(corner_runs, "max", "fast") < 3.0e5


def test_no_windup_when_the_models_table_ends_below_the_drivers_range(rig):
    """An identified model's v1 table ends at its deadband + 8 V = 9.7 V, below the 10 V
    driver limit: fully open there, v1 must stop the off-side integral (it wound up in T5
    and took the rod's flow away: 30 mrad on this plant of the acceptance sweep)."""
    # v1 as pvtool identify finds it on the bundled logs (a progressive table)
    v1 = replace(rig.valves[0], deadband=1.707, K=(
        0.0, 7.25e-9, 1.44e-8, 3.51e-8, 5.94e-8, 8.61e-8, 1.44e-7, 2.15e-7, 2.82e-7,
        3.59e-7, 4.41e-7, 4.87e-7))
    model = replace(rig, valves=(v1, *rig.valves[1:]))
    plant = perturbed_plant(model, dict(beta=1.135, K1=0.853, K2=0.869, K3=1.132,
                                        K4=1.053, K5=1.006, Gc0=0.801, Df=1.108))
    sc = Scenario(model=model, trajectory=get_trajectory("fast"), payload=1.3, plant=plant)
    assert np.abs(run_scenario(sc).frame["z1"].to_numpy()).max() < 0.01

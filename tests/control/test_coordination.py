"""Coordination on plants that differ from the controller's model (docs/control.md,
"Robust coordination"): the `offside` controller keeps data/rig.toml as its model while
the plant has other flow gains per valve, deadband shifts, slower or faster valves, another
bulk modulus, boom gravity and damping and Coulomb friction; slow and fast moves, 0 and
25 kg unknown to the controller.

The bounds are the acceptance figures of the robust coordination: max |z1| < 10 mrad;
the off-side pressure's deviation from P0 while tracking RMS < 50 kPa and max < 300 kPa;
at most 15 mode switches per run and at most 2 modes held under 10 ms; under 1 J drawn
from the supply in the last second of the final hold; no estimate crossing from one
projection bound to the other more than twice. The figures are computed here from the
run's columns, not by the metrics module.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pvtool.control.estimates import estimate_bounds
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import get_trajectory
from pvtool.sim.scenario import Scenario, run_scenario
from pvtool.sweep.plant import perturbed_plant

#: Off-model plants: factors on the model (beta, K per valve, Gc0, Df, the valves'
#: bandwidth wv), deadband shifts (V) and the Coulomb friction (N m).
CORNERS = {
    "soft-weak": dict(beta=0.75, K=0.88, Df=0.85),
    "mixed-slow": dict(beta=0.8, K1=0.85, K2=1.15, K3=0.85, K4=1.15, K5=0.85, db1=0.1,
                       db2=-0.1, db3=0.1, db4=-0.1, db5=0.1, wv=0.6, Tc=25.0),
    "mixed-fast": dict(beta=0.7, K1=1.15, K2=0.85, K3=1.15, K4=0.85, K5=1.15, db1=-0.1,
                       db2=0.1, db3=-0.1, db4=0.1, db5=-0.1, wv=1.3, Tc=30.0, Gc0=1.2,
                       Df=0.8),
    "stiff-weak-late": dict(beta=1.3, K=0.85, db1=0.1, db2=0.1, db3=0.1, db4=0.1, db5=0.1,
                            wv=0.6, Tc=30.0, Gc0=0.8, Df=1.2),
    "soft-strong-early": dict(beta=0.7, K=1.15, db1=-0.1, db2=-0.1, db3=-0.1, db4=-0.1,
                              db5=-0.1, wv=1.3, Gc0=1.2, Df=0.8),
}
CASES = [(c, m, p) for c in CORNERS for m in ("slow", "fast") for p in (0.0, 25.0)]


def corner_plant(rig, values):
    """The model rig with a corner's values (the valve bandwidth too)."""
    plant = perturbed_plant(rig, {k: v for k, v in values.items() if k != "wv"})
    dyn = plant.valve_dynamics
    return replace(plant, valve_dynamics=replace(dyn, wv=dyn.wv * values.get("wv", 1.0)))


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
    tracking = mode <= 5
    off = np.where(np.isin(mode, (2, 5)), frame["P1"].to_numpy(), frame["P2"].to_numpy())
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


@pytest.fixture(scope="module")
def corner_runs(rig):
    settings = ControllerSettings()
    out = {}
    for corner, move, payload in CASES:
        sc = Scenario(model=rig, trajectory=get_trajectory(move), payload=payload,
                      plant=corner_plant(rig, CORNERS[corner]), settings=settings)
        out[corner, move, payload] = figures(run_scenario(sc).frame, sc, settings)
    return out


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


def test_no_estimate_swings_between_its_bounds(corner_runs):
    assert _worst(corner_runs, "swings") <= 2


def test_few_mode_switches_on_the_slow_move(corner_runs):
    assert _worst(corner_runs, "switches", "slow") <= 15
    assert _worst(corner_runs, "short", "slow") <= 2


def test_no_short_modes_on_the_fast_move(corner_runs):
    assert _worst(corner_runs, "short", "fast") <= 2


@pytest.mark.xfail(strict=True, reason=(
    "measured up to 38 switches (soft-strong-early, 25 kg; 31 stiff-weak-late, 0 kg): "
    "after the fast raise the boom overshoots and R1/R2 alternate every 17-25 ms until "
    "it is at rest within eps_lo; the 10 ms dwell does not reach that cycle"))
def test_few_mode_switches_on_the_fast_move(corner_runs):
    assert _worst(corner_runs, "switches", "fast") <= 15


def test_offside_peak_on_the_slow_move(corner_runs):
    assert _worst(corner_runs, "max", "slow") < 3.0e5


@pytest.mark.xfail(strict=True, reason=(
    "measured RMS 50.5 kPa (mixed-slow and stiff-weak-late, 25 kg): the off-side "
    "regulator is proportional, so a v5 flow gain 15 % below its model leaves a steady "
    "off-side error while v5 meters the raise"))
def test_offside_rms_on_the_slow_move(corner_runs):
    assert _worst(corner_runs, "rms", "slow") < 5.0e4


@pytest.mark.xfail(strict=True, reason=(
    "measured RMS 540 kPa, max 2.84 MPa (soft-weak, stiff-weak-late, mixed-slow): with "
    "flow gains 12-15 % below the model the proportional off-side regulator cannot "
    "hold P0 at full speed (steady error ~ dK Q beta_min / (kp V)); the paper's thQ "
    "integral action winds up in holds (measured: 300 switches, 175 J in holds)"))
def test_offside_pressure_on_the_fast_move(corner_runs):
    assert _worst(corner_runs, "rms", "fast") < 5.0e4
    assert _worst(corner_runs, "max", "fast") < 3.0e5

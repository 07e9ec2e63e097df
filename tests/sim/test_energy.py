"""The energy balance of pvtool.sim.energy with a tank pressure above 0 (Pt = 100 kPa, as
identified models have; also with entrained air in the plant, alpha0 = 1e-4): supply =
work + losses + stored - Pt (Vin1 - Vin2), per phase.

Checked twice: from the plant's quadratures (energy_breakdown) and from the logged
pressures and flows re-integrated by the trapezoid rule here, which shares no code with
the plant's quadratures.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pvtool.control.trajectory import PRESETS
from pvtool.model.rigfile import load_rig
from pvtool.sim.energy import energy_breakdown, phase_names
from pvtool.sim.scenario import Scenario, run_scenario

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"
Pt = 1.0e5  # Pa
#: Bound on the energy balance's residual, as a fraction of the run's supply energy.
BOUND = 0.005
#: Entrained air of the air case (data/truth.toml's), by volume at 1 atm.
ALPHA0 = 1.0e-4


@pytest.fixture(scope="module", params=(("constant", 0.0), ("load-sensing", 0.0),
                                        ("constant", ALPHA0)), ids=("constant", "load-sensing",
                                                                    "constant-air"))
def frame(request):
    rig = load_rig(RIG)
    supply, alpha0 = request.param
    rig = replace(rig, supply=replace(rig.supply, Pt=Pt),
                  fluid=replace(rig.fluid, alpha0=alpha0))
    sc = Scenario(rig, PRESETS["slow"], payload=25.0, controller="offside", supply=supply)
    return run_scenario(sc).frame


def _trapezoid(t: np.ndarray, y: np.ndarray, m: np.ndarray) -> float:
    """Integral of ``y`` over the periods starting in mask ``m``."""
    y = np.asarray(y, dtype=float)
    return float(np.sum((0.5 * (y[1:] + y[:-1]) * np.diff(t))[m[:-1]]))


def test_balance_closes_per_phase_with_tank_pressure(frame):
    phases = energy_breakdown(frame)
    run = phases[0]
    assert {p.phase for p in phases} == {"run", "raise", "hold", "lower"}
    for p in phases:
        assert abs(p.residual) < BOUND * run.E_supply, (p.phase, p.residual, run.E_supply)
    raise_ = next(p for p in phases if p.phase == "raise")
    # the tank term matters at this Pt: without it the raise misses the bound
    assert abs(raise_.residual - raise_.E_tank) > BOUND * run.E_supply


def test_balance_from_the_logged_signals(frame):
    t = frame["t"].to_numpy()
    P1, P2, Pp = (frame[k].to_numpy() for k in ("P1", "P2", "Pp"))
    Qv = [frame[f"Qv{i}"].to_numpy() for i in range(1, 6)]
    drops = (P1 - Pt, Pp - P1, P1 - P2, Pp - P2, P2 - Pt)
    names = phase_names(frame)
    E_run = _trapezoid(t, (Pp - Pt) * frame["Qs"].to_numpy(), np.ones(len(t), bool))
    for ph in ("raise", "hold", "lower"):
        m = names == ph
        supply = _trapezoid(t, (Pp - Pt) * frame["Qs"].to_numpy(), m)
        thr = sum(_trapezoid(t, d * q, m) for d, q in zip(drops, Qv, strict=True))
        thr += _trapezoid(t, (Pt - P1) * frame["Qc1"] + (Pt - P2) * frame["Qc2"], m)
        mech = _trapezoid(t, frame["P_mech"].to_numpy(), m)
        comp = _trapezoid(t, frame["P_comp"].to_numpy(), m)
        tank = _trapezoid(t, Pt * (frame["Q1"] - frame["Q2"]).to_numpy(), m)
        assert abs(supply - (mech + thr + comp - tank)) < BOUND * E_run, ph

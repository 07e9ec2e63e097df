"""The compiled engine (fixed-step RK4) against the scipy reference (LSODA, tight
tolerances) on the same plant and controller functions: an open-loop sequence and a
closed-loop run, both on windows before any long hold (docs/engine.md, "Accuracy")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from pvtool.control.simple import PositionController
from pvtool.control.trajectory import PRESETS
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine
from pvtool.sim.reference import simulate_reference


def _compare(run: pd.DataFrame, ref: pd.DataFrame, Ps: float) -> dict[str, float]:
    assert len(run) == len(ref) and np.array_equal(run.t, ref.t)
    return {
        "dq": float(np.abs(run.q - ref.q).max()),
        "dP1": float(np.abs(run.P1 - ref.P1).max() / Ps),
        "dP2": float(np.abs(run.P2 - ref.P2).max() / Ps),
        "dE_cp": float(abs(run.E_supply.iloc[-1] - ref.E_supply.iloc[-1])
                       / max(ref.E_supply.iloc[-1], 1.0)),
        "dVin1": float(np.abs(run.Vin1 - ref.Vin1).max() / np.abs(ref.Vin1).max()),
    }


def test_open_loop_engine_matches_reference(gentle_run) -> None:
    case = gentle_run
    ref = simulate_reference(case.engine, case.x0, 2.0, case.pp).frame
    f = case.frame
    assert f.P1.min() > -1e5 and f.P2.min() > -1e5  # no cavitation in the sequence
    d = _compare(f, ref, case.pp.rig.supply.Ps)
    assert d["dq"] < 1e-4, f"max |dq| = {d['dq']:.3g} rad"
    assert d["dP1"] < 0.01 and d["dP2"] < 0.01, f"max |dP| / Ps: {d}"
    assert d["dE_cp"] < 1e-3 and d["dVin1"] < 1e-3, f"quadratures differ: {d}"
    assert np.abs(f.q - f.q.iloc[0]).max() > 0.1, "the sequence must actually move the boom"


@pytest.mark.parametrize("alpha0", [0.0, 1e-4], ids=["no air", "entrained air"])
def test_closed_loop_engine_matches_reference(rig: Rig, alpha0: float) -> None:
    """With entrained air too (data/truth.toml's 1e-4: its own engine structure)."""
    traj = PRESETS["slow"]
    plant = make_plant("programmable")
    rig = dataclasses.replace(rig, fluid=dataclasses.replace(rig.fluid, alpha0=alpha0))
    pp = PlantParams(rig, mL=25.0)  # a payload the controller does not know about
    eng = Engine(plant, PositionController(traj), pp)
    x0 = plant.initial_state(traj.q0, pp)
    t_end = 2.5  # raise starts at 0.5 s: two seconds of the move, no long hold
    run = eng.run(x0, t_end, pp).frame
    ref = simulate_reference(eng, x0, t_end, pp).frame
    d = _compare(run, ref, rig.supply.Ps)
    assert d["dq"] < 1e-4, f"max |dq| = {d['dq']:.3g} rad"
    assert d["dP1"] < 0.01 and d["dP2"] < 0.01, f"max |dP| / Ps: {d}"
    # the controller's decisions are the same: same logged error, same commands
    assert np.abs(run.z1 - ref.z1).max() < 1e-4
    assert run.q.iloc[-1] - traj.q0 > 0.1, "the boom must follow the raise"
    assert np.abs(run.z1).max() < 0.02, "position controller lost the slow trajectory"

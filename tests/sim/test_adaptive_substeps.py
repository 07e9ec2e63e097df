"""Adaptive RK4 substeps: the stiffness bound picks enough substeps where the plant is
stiff (cross-port valve wide open at a small pressure drop), one where it is not, and the
result agrees with the scipy reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.reference import simulate_reference

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"


@pytest.fixture(scope="module")
def cross_port():
    """Hold, then open the cross-port valve v3 fully: P1 and P2 equalise (dP -> 0)."""
    rig = load_rig(RIG)
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=0.0)
    sched = CommandSchedule((0.0, 0.05), ((0, 0, 0, 0, 0), (0, 0, 10.0, 0, 0)))
    ctrl = OpenLoopController(sched)
    x0 = plant.initial_state(0.0, pp)
    return plant, ctrl, pp, x0


def test_stiff_periods_get_more_substeps(cross_port):
    plant, ctrl, pp, x0 = cross_port
    f = Engine(plant, ctrl, pp, SimConfig()).run(x0, 0.3, pp).frame
    before = f[f.t < 0.05]
    after = f[f.t > 0.1]
    assert (before.n_sub == 1).all()
    # |P1 - P2| tiny, v3 wide open: lambda ~ 1e4 1/s, i.e. 10 substeps for |lambda h| < 1
    assert after.n_sub.median() >= 10
    assert after.n_sub.min() >= 4
    # the bound really is needed: one RK4 step per period rings here (spurious P1 - P2
    # oscillation, errors beyond 1 % of Ps)
    g = Engine(plant, ctrl, pp, SimConfig(adaptive=False, substeps=1)).run(x0, 0.3, pp).frame
    assert np.abs(f.P1 - g.P1).max() > 0.01 * pp.rig.supply.Ps


def test_adaptive_agrees_with_reference(cross_port):
    plant, ctrl, pp, x0 = cross_port
    eng = Engine(plant, ctrl, pp, SimConfig())
    f = eng.run(x0, 0.3, pp).frame
    g = simulate_reference(eng, x0, 0.3, pp).frame
    Ps = pp.rig.supply.Ps
    assert np.abs(f.q - g.q).max() < 1e-6
    assert max(np.abs(f.P1 - g.P1).max(), np.abs(f.P2 - g.P2).max()) < 1e-3 * Ps


def test_without_a_c_compiler_the_engine_runs_interpreted_with_a_notice(cross_port,
                                                                         monkeypatch, caplog):
    import pvtool.codegen.compile as comp
    from pvtool.sim import engine as engine_mod

    plant, ctrl, pp, x0 = cross_port
    compiled = Engine(plant, ctrl, pp, SimConfig(chunk=50)).run(x0, 0.1, pp).frame
    monkeypatch.setattr(comp, "find_compiler", lambda: None)
    monkeypatch.setattr(engine_mod, "_LOADED", {})
    with caplog.at_level("WARNING", logger="pvtool"):
        run = Engine(plant, ctrl, pp, SimConfig(chunk=50)).run(x0, 0.1, pp)
    assert run.compile.mode == "interpreted"
    assert any("no C compiler" in r.message for r in caplog.records)
    assert np.abs(run.frame.P1 - compiled.P1).max() < 1e-6 * pp.rig.supply.Ps

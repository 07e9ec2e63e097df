"""The step choice's parts (pvtool.sim.stepchoice): the crossing time of an opening's path
against the exact solution of Eq. (6), and a period split at a supply path's deadband,
where the load-sensing pump's pressure rate jumps, against the scipy reference
(docs/engine.md, "Step control")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.model.params import Rig, ValveDynamics
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.reference import simulate_reference
from pvtool.sim.stepchoice import crossing_time, opening_path

DYN = ValveDynamics(wv=353.6, zv=1.03)  # the nominal rig's


#: Eq. (6)'s system matrix of [x - v, xd] and its modes (the valve is overdamped).
A = np.array([[0.0, 1.0], [-DYN.wv**2, -2.0 * DYN.zv * DYN.wv]])
POLES, MODES = np.linalg.eig(A)


def _exact(x0: float, xd0: float, v: float, t):
    """The opening at ``t`` (s, a number or an array) under the held command ``v``."""
    amp = np.linalg.solve(MODES, np.array([x0 - v, xd0]))
    return v + np.real(np.exp(np.multiply.outer(t, POLES)) @ (MODES[0] * amp))


def test_crossing_time_matches_the_exact_path() -> None:
    """Random openings (up to 800 V/s, commands up to 10 V away, some reversing within
    the period) that cross 2 V once in 1 ms: the predicted time within 1e-7 s."""
    rng = np.random.default_rng(3)
    h, level, checked = 1e-3, 2.0, 0
    for _ in range(400):
        x0, xd0, v = rng.uniform(0.0, 4.0), rng.uniform(-800.0, 800.0), rng.uniform(0, 10)
        grid = np.linspace(0.0, h, 401)
        g = _exact(x0, xd0, v, grid) - level
        sign_changes = np.flatnonzero(np.diff(np.sign(g)))
        if len(sign_changes) != 1:
            continue
        k = sign_changes[0]
        exact = brentq(lambda t, a=(x0, xd0, v): _exact(*a, t) - level, grid[k],
                       grid[k + 1], xtol=1e-15)
        assert abs(float(crossing_time(opening_path(x0, xd0, v, DYN), level, h)) - exact) \
            < 1e-7
        checked += 1
    assert checked > 30
    # the modes agree with the matrix exponential
    assert _exact(2.5, -300.0, 1.0, 7e-4) == pytest.approx(
        1.0 + (expm(A * 7e-4) @ np.array([1.5, -300.0]))[0], rel=1e-12)
    # no crossing: the period's end
    assert float(crossing_time(opening_path(1.0, 0.0, 1.5, DYN), level, h)) == h


@pytest.fixture(scope="module")
def supply_opening(rig: Rig):
    """A load-sensing pump at standby; v2 opens (and later closes) through its deadband,
    the rod chamber shut: the load sense switches from tank to the head chamber (2.3 MPa)
    and back (3.1 MPa), and the pump's pressure rate jumps by 60-100 MPa/s."""
    rig = dataclasses.replace(rig, supply=dataclasses.replace(rig.supply, model="load-sensing"))
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=25.0)
    sched = CommandSchedule((0.0, 0.02, 0.15), ((0, 0, 0, 0, 0), (0, 3.0, 0, 0, 0),
                                                (0, 0, 0, 0, 0)))
    eng = Engine(plant, OpenLoopController(sched), pp, SimConfig())
    x0 = plant.initial_state(-0.2, pp)
    return eng, x0, pp


def test_split_period_matches_the_reference(supply_opening) -> None:
    eng, x0, pp = supply_opening
    run = eng.run(x0, 0.25, pp).frame
    ref = simulate_reference(eng, x0, 0.25, pp).frame
    x2 = run["x2"].to_numpy()
    crossing = np.flatnonzero((x2[:-1] - 2.0) * (x2[1:] - 2.0) < 0)
    assert len(crossing) == 2  # v2 opens, then closes
    assert (run["n_sub"].to_numpy()[crossing] % 2 == 0).all()  # split: two equal runs
    # a 1 ms step across the jump would miss the pump pressure by up to 30 kPa
    assert np.abs(run["Pp"] - ref["Pp"]).max() < 20.0  # Pa; 3.3 Pa measured
    # the chambers: 103 Pa measured, at the pump line's check valve (Pp passing P1 with
    # v2 open, a kink the step choice does not track), 8 Pa elsewhere
    assert max(np.abs(run["P1"] - ref["P1"]).max(), np.abs(run["P2"] - ref["P2"]).max()) \
        < 250.0

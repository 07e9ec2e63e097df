"""The chunk as a C loop over the period function (pvtool.sim.loop) gives the same run,
bit for bit, as the unrolled chain of periods, for a controller with a state, over
several chunks and a padded last one. (Controllers without states run through the loop
in every other engine test.)"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pvtool.control.simple import PositionController
from pvtool.control.trajectory import PRESETS
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.compile import find_compiler
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.loop import loop_source

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")


class IntegratingPosition(PositionController):
    """The position controller with an integral of the tracking error as its state
    (its command has ki * integral added), so the loop must carry a controller state."""

    name = "position-pi"
    state_names = ("zi",)
    log_names = ("q_d", "z1", "zi")
    ki = 40.0

    def step(self, t, y, c, w, P):
        cmd, _, log = super().step(t, y, c, [w[0] - self.ki * c[0], w[1]], P)
        zi = c[0] + 1e-3 * (y[0] - w[0])
        return cmd, [zi], {"q_d": w[0], "z1": y[0] - w[0], "zi": zi}


def test_loop_equals_the_unrolled_chain(rig: Rig) -> None:
    traj = PRESETS["slow"]
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=25.0)
    x0 = plant.initial_state(traj.q0, pp)
    runs = {}
    for loop in (True, False):
        eng = Engine(plant, IntegratingPosition(traj), pp, SimConfig(chunk=64, loop=loop))
        runs[loop] = eng.run(x0, 1.5, pp)  # 1500 periods: 23 chunks, the last padded
        assert runs[loop].compile.mode in ("compiled", "cached")
    a, b = runs[True], runs[False]
    assert a.compile.path != b.compile.path  # two different libraries
    pd.testing.assert_frame_equal(a.frame, b.frame, check_exact=True)
    f = a.frame
    assert len(f) == 1500 and np.isfinite(f.drop(columns="mode", errors="ignore")
                                           .select_dtypes("number")).all().all()
    assert f.q.iloc[-1] - f.q.iloc[0] > 0.05  # the boom moved: not a trivially equal run
    assert f.zi.abs().max() > 0


def test_loop_refuses_a_chunk_named_like_a_callee(rig: Rig) -> None:
    eng = Engine(make_plant("programmable"), PositionController(PRESETS["slow"]),
                 PlantParams(rig))
    fns = eng.functions
    with pytest.raises(ValueError, match="pv_step"):
        loop_source(fns.step_fn, fns.step_fn, fns.prep_fn, fns.prepc_fn, 10)

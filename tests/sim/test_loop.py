"""The chunk as a C loop over the period function (pvtool.sim.loop) gives the same run,
bit for bit, as the unrolled chain of periods, for a controller with a state, over
several chunks and a padded last one. (Controllers without states run through the loop
in every other engine test.)"""

from __future__ import annotations

import threading

import numpy as np
import pandas as pd
import pytest

from pvtool.codegen.compile import find_compiler
from pvtool.control.simple import PositionController
from pvtool.control.trajectory import PRESETS
from pvtool.model.pack import flatten
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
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


def _engine(rig: Rig, loop: bool = True) -> Engine:
    pp = PlantParams(rig, mL=25.0)
    return Engine(make_plant("programmable"), IntegratingPosition(PRESETS["slow"]), pp,
                  SimConfig(chunk=64, loop=loop))


def test_loop_equals_the_unrolled_chain(rig: Rig) -> None:
    traj = PRESETS["slow"]
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=25.0)
    x0 = plant.initial_state(traj.q0, pp)
    runs = {}
    for loop in (True, False):
        runs[loop] = _engine(rig, loop).run(x0, 1.5, pp)  # 23 chunks, the last padded
        assert runs[loop].compile.mode in ("compiled", "cached")
    a, b = runs[True], runs[False]
    assert a.compile.path != b.compile.path  # two different libraries
    pd.testing.assert_frame_equal(a.frame, b.frame, check_exact=True)
    f = a.frame
    assert len(f) == 1500 and np.isfinite(f.drop(columns="mode", errors="ignore")
                                           .select_dtypes("number")).all().all()
    assert f.q.iloc[-1] - f.q.iloc[0] > 0.05  # the boom moved: not a trivially equal run
    assert f.zi.abs().max() > 0


def test_threads_calling_one_library_at_once_get_their_own_buffers(rig: Rig) -> None:
    """Two threads run chunks of different payloads through the same compiled function
    at the same time (a Dask worker with several threads): each gets what it gets alone
    (the loop keeps its states in the work buffer, which must not be shared)."""
    eng = _engine(rig)
    eng.prepare()
    fn = eng._chunk_fn
    plant = eng.plant
    cases = []
    for mL in (0.0, 25.0):
        pp = PlantParams(rig, mL=mL)
        x0 = plant.initial_state(PRESETS["slow"].q0, pp)
        _, W = eng.exogenous(0.064 * 8, pp)
        args = [(x0, eng.controller.initial_state(x0[:4]), W[:, k * 64:(k + 1) * 64], 1e-3,
                 flatten(pp)[1], flatten(eng.controller.params)[1]) for k in range(8)]
        cases.append(args)
    alone = [[np.array(fn(*a)[2]) for a in args] for args in cases]
    assert not np.array_equal(alone[0][3], alone[1][3])
    got: list[list[np.ndarray]] = [[], []]

    def work(i: int) -> None:
        for _ in range(25):
            got[i] = [np.array(fn(*a)[2]) for a in cases[i]]
            if any(not np.array_equal(g, w) for g, w in zip(got[i], alone[i], strict=True)):
                return

    threads = [threading.Thread(target=work, args=(i,)) for i in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in (0, 1):
        assert all(np.array_equal(g, w) for g, w in zip(got[i], alone[i], strict=True))


def test_loop_refuses_a_chunk_named_like_a_callee(rig: Rig) -> None:
    eng = Engine(make_plant("programmable"), PositionController(PRESETS["slow"]),
                 PlantParams(rig))
    fns = eng.functions
    with pytest.raises(ValueError, match="pv_step"):
        loop_source(fns.step_fn, fns.step_fn, fns.prep_fn, fns.prepc_fn, 10)

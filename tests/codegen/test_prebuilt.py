"""Tests of pvtool.codegen.prebuilt: a compiled engine library handed to another process runs
there without its CasADi graph, with the same results; a reference that does not hold
(another CPU, a damaged or missing library) falls back to building the graph."""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pvtool.sim.engine as engine_module
from pvtool.codegen import prebuilt
from pvtool.codegen.cache import record_path
from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine

#: Raise on v2 + v5, then close.
RAISE = CommandSchedule((0.0, 0.1, 0.6), ((0.0,) * 5, (0.0, 3.0, 0.0, 0.0, 3.0), (0.0,) * 5))

#: A worker: registers the reference, runs the same engine with graph building disabled.
WORKER = textwrap.dedent("""
    import pickle, sys
    import numpy as np
    from pvtool.control.openloop import OpenLoopController
    from pvtool.model.plant import PlantParams, make_plant
    from pvtool.model.rigfile import load_rig
    from pvtool.codegen import prebuilt
    from pvtool.sim.engine import Engine

    def no_graph(self):
        raise AssertionError("the worker built the CasADi graph")

    Engine._build = no_graph
    ref, rig_path, schedule, out = pickle.load(open(sys.argv[1], "rb"))
    prebuilt.register((ref,))
    pp = PlantParams(load_rig(rig_path), mL=25.0)
    plant = make_plant("programmable")
    eng = Engine(plant, OpenLoopController(schedule), pp)
    run = eng.run(plant.initial_state(-0.2, pp), 1.5, pp)
    np.savez(out, mode=eng.compile_info.mode, **run.columns)
""")


@pytest.fixture()
def fresh_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """This process as a new worker: no functions built, no library loaded, no refs."""
    monkeypatch.setattr(engine_module, "_BUILT", {})
    monkeypatch.setattr(engine_module, "_LOADED", {})
    monkeypatch.setattr(prebuilt, "_REFS", {})


def _engine(rig: Rig) -> tuple[Engine, PlantParams]:
    pp = PlantParams(rig, mL=25.0)
    return Engine(make_plant("programmable"), OpenLoopController(RAISE), pp), pp


def _parent(rig: Rig):
    eng, pp = _engine(rig)
    info = eng.prepare()
    ref = prebuilt.library_ref(eng.structure_key(), eng.chunk_function, info)
    assert ref is not None and ref.path == info.path
    return eng, pp, ref


def test_another_process_runs_the_library_without_the_graph(rig: Rig, tmp_path: Path):
    eng, pp, ref = _parent(rig)
    want = eng.run(eng.plant.initial_state(-0.2, pp), 1.5, pp).columns
    job = tmp_path / "job.pkl"
    job.write_bytes(pickle.dumps((ref, Path(__file__).resolve().parents[2] / "data" /
                                  "rig.toml", RAISE,
                                  tmp_path / "out.npz")))
    done = subprocess.run([sys.executable, "-c", WORKER, str(job)], capture_output=True,
                          text=True, timeout=300, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    got = np.load(tmp_path / "out.npz")
    assert str(got["mode"]) == "cached"
    assert sorted(k for k in got.files if k != "mode") == sorted(want)
    for k, v in want.items():
        assert np.array_equal(got[k], v), k  # the same library, the same bits


@pytest.mark.parametrize("spoil", ["cpu", "missing", "truncated"])
def test_a_reference_that_does_not_hold_builds_the_graph(rig: Rig, tmp_path: Path,
                                                          fresh_process, spoil: str,
                                                          monkeypatch: pytest.MonkeyPatch):
    eng, pp, ref = _parent(rig)
    want = eng.run(eng.plant.initial_state(-0.2, pp), 1.5, pp).columns
    monkeypatch.setattr(engine_module, "_LOADED", {})  # the worker has loaded nothing
    copy = tmp_path / ref.path.name
    shutil.copy(ref.path, copy)
    shutil.copy(record_path(ref.path), record_path(copy))
    if spoil == "cpu":
        bad = prebuilt.LibraryRef(**{**ref.__dict__, "path": copy, "cpu": "another CPU"})
    elif spoil == "missing":
        bad = prebuilt.LibraryRef(**{**ref.__dict__, "path": tmp_path / "gone.so"})
    else:
        os.truncate(copy, 4096)
        bad = prebuilt.LibraryRef(**{**ref.__dict__, "path": copy})
    assert prebuilt.load(ref.key) is None  # nothing registered yet
    prebuilt.register((bad,))
    assert prebuilt.load(ref.key) is None
    worker, _ = _engine(rig)
    run = worker.run(worker.plant.initial_state(-0.2, pp), 1.5, pp)
    assert worker.functions is engine_module._BUILT[ref.key]  # it built its graph
    assert run.compile.path == ref.path  # and found the library in the cache
    for k, v in want.items():
        assert np.array_equal(run.columns[k], v), k

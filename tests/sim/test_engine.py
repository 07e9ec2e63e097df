"""Tests of pvtool.sim.engine: caching of the compiled period function, numeric parameters
as inputs (no recompilation), compiled vs interpreted code, and the result frame."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import pvtool.sim.engine as engine_module
from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.control.simple import PositionController, PositionGains
from pvtool.control.trajectory import PRESETS
from pvtool.errors import NumericalError
from pvtool.model.params import Rig
from pvtool.model.plant import QUADRATURES, PlantParams, make_plant
from pvtool.model.valves import flow_gain, reg_sqrt
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.results import SIGNALS
from pvtool.sim.schedule import PlantSchedule, Schedule

#: Raise on v2 + v5 and close in steps (closing at once from speed would cavitate).
RAISE = CommandSchedule((0.0, 0.1, 0.5, 0.6, 0.7),
                        ((0.0,) * 5, (0.0, 3.0, 0.0, 0.0, 3.0), (0.0, 2.6, 0.0, 0.0, 2.6),
                         (0.0, 2.25, 0.0, 0.0, 2.25), (0.0,) * 5))


def _engine(rig: Rig, mL: float = 0.0, config: SimConfig | None = None) -> Engine:
    return Engine(make_plant("programmable"), OpenLoopController(RAISE), PlantParams(rig, mL=mL),
                  config)


@pytest.fixture(scope="module")
def raise_engine(rig: Rig) -> Engine:
    """An engine of the RAISE structure, compiled (or loaded) once for this module."""
    eng = _engine(rig)
    eng.prepare()
    return eng


@pytest.fixture()
def compile_calls(raise_engine: Engine, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """With the RAISE structure warm, record every later call of the compiler."""
    calls: list[str] = []
    for name in ("compile_function", "compile_loop"):  # the unrolled chain, the loop
        real = getattr(engine_module, name)

        def counting(fn, *args, _real=real, **kw):
            calls.append(fn.name())
            return _real(fn, *args, **kw)

        monkeypatch.setattr(engine_module, name, counting)
    return calls


def test_compile_then_load_then_disk_cache(rig: Rig, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PVTOOL_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(engine_module, "_LOADED", {})  # a fresh process, an empty cache
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    x0 = plant.initial_state(-0.2, pp)
    first = _engine(rig)
    run1 = first.run(x0, 0.3, pp)
    assert run1.compile.mode == "compiled" and run1.compile.seconds > 0
    assert run1.compile.path is not None and run1.compile.path.parent == tmp_path
    # same structure, same process: the loaded function is reused
    run2 = _engine(rig).run(x0, 0.3, pp)
    assert run2.compile.mode == "loaded" and run2.compile.seconds == 0.0
    # same structure, new process: the library is found on disk
    monkeypatch.setattr(engine_module, "_LOADED", {})
    run3 = _engine(rig).run(x0, 0.3, pp)
    assert run3.compile.mode == "cached" and run3.compile.seconds == 0.0
    assert np.array_equal(run1.frame.P1, run3.frame.P1)
    # a second run on the first engine did not compile either, and must not say so
    again = first.run(x0, 0.3, pp)
    assert again.compile.mode in ("cached", "loaded") and again.compile.seconds == 0.0, (
        f"second run of an engine reports {again.compile.mode!r} with "
        f"{again.compile.seconds:.2f} s of compile time although nothing was compiled")


def test_second_engine_of_the_same_structure_does_not_recompile(
        rig: Rig, compile_calls: list[str]) -> None:
    pp = PlantParams(rig)
    run = _engine(rig).run(make_plant("programmable").initial_state(-0.2, pp), 0.5, pp)
    assert run.compile.mode in ("cached", "loaded"), run.compile
    assert run.compile.seconds == 0.0
    assert compile_calls == []


def test_payload_changes_the_result_not_the_code(rig: Rig, compile_calls: list[str]) -> None:
    plant = make_plant("programmable")
    eng = _engine(rig)
    runs = {}
    for mL in (0.0, 25.0):
        pp = PlantParams(rig, mL=mL)
        runs[mL] = eng.run(plant.initial_state(-0.2, pp), 1.0, pp)
        assert runs[mL].compile.mode in ("cached", "loaded")
    assert compile_calls == []
    f0, f25 = runs[0.0].frame, runs[25.0].frame
    # heavier payload: higher holding pressure at rest, slower raise on the same openings
    c, a = rig.cylinder, rig.arm
    xp0 = f0.xp.iloc[0]
    extra = 25.0 * a.g * a.le * np.cos(-0.2 + a.psi) / xp0 / c.A1
    assert f25.P1.iloc[0] - f0.P1.iloc[0] == pytest.approx(extra, rel=1e-9)
    up0, up25 = f0.q.iloc[500] - f0.q.iloc[0], f25.q.iloc[500] - f25.q.iloc[0]
    assert 0 < up25 < up0, (up0, up25)
    # the result is not just shifted: the lighter boom also reaches a higher speed
    assert f0.qd.max() > f25.qd.max() > 0


def test_schedules_change_the_result_not_the_code(rig: Rig, compile_calls: list[str]) -> None:
    """Payload and disturbance schedules are per-period inputs: a payload picked up
    during the run, a torque ramp, their times and values, none of them recompiles."""
    plant = make_plant("programmable")
    eng = _engine(rig)
    pp = PlantParams(rig)
    x0 = plant.initial_state(-0.2, pp)
    frames = {}
    for name, sched in (
            ("none", None),
            ("pickup", PlantSchedule(Schedule((0.0, 0.3), (0.0, 25.0)))),
            ("later", PlantSchedule(Schedule((0.0, 0.6), (0.0, 40.0)))),
            ("torque", PlantSchedule(disturbance=Schedule((0.0, 0.2, 0.5), (0.0, 0.0, 400.0),
                                                          "linear")))):
        run = eng.run(x0, 1.0, pp, schedule=sched)
        assert run.compile.mode in ("cached", "loaded"), run.compile
        frames[name] = run.frame
    assert compile_calls == []
    f0 = frames["none"]
    for name, k in (("pickup", 300), ("later", 600), ("torque", 201)):
        f = frames[name]
        assert np.array_equal(f.q[:k], f0.q[:k]), name  # identical until the input changes
        assert not np.allclose(f.q, f0.q), name
    assert frames["later"].mL.iloc[-1] == 40.0 and frames["torque"].T_dist.iloc[-1] == 400.0


def test_other_numbers_do_not_recompile_either(rig: Rig, compile_calls: list[str]) -> None:
    plant = make_plant("programmable")
    stiff = dataclasses.replace(rig, fluid=dataclasses.replace(rig.fluid, beta=1.4e9))
    eng = _engine(rig, config=SimConfig(dt=5e-4))  # dt is an input too
    out = {}
    for name, r in (("nominal", rig), ("stiff", stiff)):
        pp = PlantParams(r)
        run = eng.run(plant.initial_state(-0.2, pp), 0.5, pp)
        out[name] = run.frame
        assert run.compile.mode in ("cached", "loaded"), run.compile
    assert compile_calls == []
    assert len(out["nominal"]) == 1000  # 0.5 s at 0.5 ms
    assert not np.allclose(out["nominal"].P1, out["stiff"].P1)


def test_controller_gains_do_not_recompile(rig: Rig, compile_calls: list[str]) -> None:
    plant = make_plant("programmable")
    traj = PRESETS["slow"]
    pp = PlantParams(rig)
    x0 = plant.initial_state(traj.q0, pp)
    ref = Engine(plant, PositionController(traj), pp).run(x0, 1.5, pp)  # may compile
    n = len(compile_calls)
    soft = Engine(plant, PositionController(traj, PositionGains(kp=5.0)), pp)
    run = soft.run(x0, 1.5, pp)
    assert run.compile.mode in ("cached", "loaded")
    assert len(compile_calls) == n
    assert np.abs(run.frame.z1).max() > np.abs(ref.frame.z1).max()  # softer gain, more error


def test_tables_of_other_lengths_get_their_own_code(rig: Rig, raise_engine: Engine) -> None:
    """Same number of parameters, different table lengths (v1 one knot more, v2 one less):
    a different structure, which must not reuse the function built for the nominal rig."""
    v1, v2 = rig.valves[0], rig.valves[1]
    v1b = dataclasses.replace(v1, opening_grid=(*v1.opening_grid, 9.0), K=(*v1.K, 6.5e-7))
    v2b = dataclasses.replace(v2, opening_grid=v2.opening_grid[:-1], K=v2.K[:-1])
    other = dataclasses.replace(rig, valves=(v1b, v2b, *rig.valves[2:]))
    plant = make_plant("programmable")  # raise_engine: the nominal structure is loaded
    pp = PlantParams(other)
    try:
        f = _engine(other).run(plant.initial_state(-0.2, pp), 0.5, pp).frame
    except NumericalError as err:
        pytest.fail(f"the rig with re-sized tables ran with the nominal rig's code: {err}")
    Qv2 = flow_gain(f.x2.to_numpy(), v2b) * reg_sqrt(other.supply.Ps - f.P1.to_numpy(),
                                                      other.dPt)
    assert np.allclose(f.Qv2, Qv2, rtol=1e-12, atol=1e-18)
    assert f.Qv2.max() > 1e-5


def test_compiled_and_interpreted_runs_agree(rig: Rig, raise_engine: Engine) -> None:
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=25.0)
    x0 = plant.initial_state(-0.2, pp)
    vm = _engine(rig, 25.0, SimConfig(compile=False, chunk=250))
    run_vm = vm.run(x0, 0.5, pp)
    assert run_vm.compile.mode in ("interpreted", "loaded")
    run_c = raise_engine.run(x0, 0.5, pp)
    for col in ("q", "qd", "P1", "P2", "x2", "E_supply"):
        a, b = run_vm.frame[col].to_numpy(), run_c.frame[col].to_numpy()
        assert np.allclose(a, b, rtol=1e-10, atol=1e-12 * np.abs(b).max()), col


def test_chunks_join_seamlessly(rig: Rig, raise_engine: Engine) -> None:
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    x0 = plant.initial_state(-0.2, pp)
    one = raise_engine.run(x0, 0.9, pp).frame  # a single padded chunk of 1000
    many = _engine(rig, config=SimConfig(chunk=250, compile=False)).run(x0, 0.9, pp).frame
    assert len(one) == len(many) == 900
    assert np.allclose(one.q, many.q, rtol=0, atol=1e-12)
    assert np.allclose(one.P1, many.P1, rtol=1e-10)


def test_frame_has_the_documented_columns(gentle_run) -> None:
    f = gentle_run.frame
    expected = {"t", "q", "qd", "P1", "P2", *(f"v{i}" for i in range(1, 6)),
                *(f"x{i}" for i in range(1, 6)), *SIGNALS, "Pp", *QUADRATURES, "E_thr",
                "E_comp", "E_tank"}
    assert expected <= set(f.columns), expected - set(f.columns)
    assert np.allclose(np.diff(f.t), 1e-3) and f.t.iloc[0] == 0.0
    # commands are the zero-order-held schedule, the openings lag behind them
    k = int(np.searchsorted(f.t, 0.1 - 1e-12))
    assert f.v2.iloc[k] == 3.2 and f.x2.iloc[k] == 0.0 and 0 < f.x2.iloc[k + 5] < 3.2


def test_clear_empties_the_process_caches(rig: Rig, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine_module, "_BUILT", {})
    monkeypatch.setattr(engine_module, "_LOADED", {})
    eng = _engine(rig)
    eng.prepare()
    assert engine_module._BUILT and engine_module._LOADED
    engine_module.clear()
    assert not engine_module._BUILT and not engine_module._LOADED
    # an existing engine keeps its functions; a new one builds them again
    assert isinstance(eng.functions, engine_module.EngineFunctions)
    again = _engine(rig)
    assert again.functions is not eng.functions
    assert again.prepare().mode in ("cached", "compiled")


#: Part of the frame: E_comp needs the volumes V1 and V2 as logged signals.
PART = ("E_supply", "q", "t", "Qv3", "E_comp", "no_such")


def _part_run(rig: Rig, config: SimConfig) -> tuple[Engine, dict, dict]:
    """A 1.5 s raise (two chunks, the second padded) on the full engine and on one built
    for :data:`PART`."""
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=25.0)
    x0 = plant.initial_state(-0.2, pp)
    full = Engine(plant, OpenLoopController(RAISE), pp, config).run(x0, 1.5, pp)
    part_engine = Engine(plant, OpenLoopController(RAISE), pp, config, columns=PART)
    return part_engine, full.frame, part_engine.run(x0, 1.5, pp).columns


def test_columns_build_an_engine_that_logs_and_computes_less(rig: Rig,
                                                             raise_engine: Engine) -> None:
    """Compiled: the columns of the full frame to rounding (the C compiler fuses
    multiply-adds differently in the smaller code; the next test shows the arithmetic
    is the same)."""
    engine, full, part = _part_run(rig, raise_engine.config)
    assert list(part) == ["t", "q", "Qv3", "E_supply", "E_comp"]
    assert engine.log_rows.signals == ("V1", "V2", "Qv3") and engine.log_rows.controller == ()
    plant = engine.plant
    rows = engine.functions.chunk_fn.size1_out(2)
    assert rows == plant.n_x + plant.n_u + 3 < raise_engine.functions.chunk_fn.size1_out(2)
    assert engine.structure_key() != raise_engine.structure_key()
    for k, v in part.items():
        assert v.flags.c_contiguous
        ref = full[k].to_numpy()
        assert np.max(np.abs(v - ref)) <= 1e-12 * np.max(np.abs(ref)), k


def test_columns_engine_does_the_same_arithmetic(rig: Rig) -> None:
    """In CasADi's virtual machine (no C compiler in between) the engine built for part
    of the frame gives the full engine's columns bit for bit."""
    _, full, part = _part_run(rig, SimConfig(compile=False))
    for k, v in part.items():
        assert np.array_equal(v, full[k].to_numpy()), k


def test_exogenous_inputs_kept_per_engine_equal_a_fresh_computation(rig: Rig) -> None:
    """The controller's rows of W are kept per engine and run length: a later run with
    another schedule gets its own plant rows (the kept rows do not leak a schedule), the
    same matrix as a fresh engine's and as the rows computed one by one; the times handed
    out are a copy (changing them does not change the kept ones)."""
    pp = PlantParams(rig, mL=5.0)
    pickup = PlantSchedule(Schedule((0.0, 0.3), (5.0, 25.0)))
    torque = PlantSchedule(disturbance=Schedule((0.0, 0.2, 0.5), (0.0, 0.0, 400.0), "linear"))
    eng = _engine(rig, mL=5.0)
    for sched in (None, pickup, torque, None, pickup):
        t, W = eng.exogenous(0.8, pp, sched, periods=1000)
        t_new, W_new = _engine(rig, mL=5.0).exogenous(0.8, pp, sched, periods=1000)
        full = sched or PlantSchedule.constant(5.0)
        ref = np.vstack([t, eng.controller.exogenous(t), full.inputs(t, rig.arm)])
        assert np.array_equal(t, np.arange(800) * 1e-3) and np.array_equal(t, t_new)
        assert np.array_equal(W, W_new) and np.array_equal(W[:, :800], ref)
        assert W.flags.f_contiguous and W.shape == (ref.shape[0], 1000)
        # the padding repeats the last period, without a qd jump
        assert np.array_equal(W[:-1, 800:], np.repeat(ref[:-1, -1:], 200, axis=1))
        assert (W[-1, 800:] == 1.0).all()
        t[:] = -1.0
    assert not np.array_equal(eng.exogenous(0.8, pp, pickup)[1][-3:],
                              eng.exogenous(0.8, pp, torque)[1][-3:])
    t_short, W_short = eng.exogenous(0.5, pp)  # another length: its own rows
    assert np.array_equal(W_short, _engine(rig, mL=5.0).exogenous(0.5, pp)[1])
    assert len(t_short) == 500 and W_short.shape[1] == 500

"""Tests of the divergence guard: NaN/Inf or a pressure outside [vacuum, 100 MPa] stops
a run with a NumericalError naming the time and the state."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.errors import NumericalError
from pvtool.model.params import CheckValves, Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine
from pvtool.sim.guard import P_MAX, P_MIN, check_states
from pvtool.sim.reference import simulate_reference

NAMES = make_plant("programmable").state_names


def _states(n: int = 10) -> tuple[np.ndarray, np.ndarray]:
    X = np.zeros((len(NAMES) + 3, n))  # extra rows below the states are not checked
    X[NAMES.index("P1")] = 2e6
    X[NAMES.index("P2")] = 1e6
    return X, np.arange(n) * 1e-3


def _message(X: np.ndarray, t: np.ndarray) -> str:
    with pytest.raises(NumericalError) as info:
        check_states(X, t, NAMES)
    msg = str(info.value)
    assert "\n" not in msg, msg
    return msg


def test_plausible_states_pass() -> None:
    X, t = _states()
    X[NAMES.index("P1"), 3] = P_MIN  # the limits themselves are allowed
    X[NAMES.index("P2"), 4] = P_MAX
    X[-1] = np.nan  # rows beyond the named states are not the guard's business
    check_states(X, t, NAMES)
    X[NAMES.index("E_thr3")] = X[NAMES.index("Vin2")] = 1.5e308  # their sum overflows
    check_states(X, t, NAMES)


@pytest.mark.parametrize("name", ["q", "qd", "P1", "P2", "x3", "xd5", "Pp", "E_thr3", "Vin2"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state_names_time_and_state(name: str, bad: float) -> None:
    X, t = _states()
    X[NAMES.index(name), 7] = bad
    msg = _message(X, t)
    assert "t = 0.0070 s" in msg and re.search(rf"\b{name} = ", msg), msg


_UNITS = {"Pa": 1.0, "kPa": 1e3, "bar": 1e5, "MPa": 1e6}


def _shown_pressure(msg: str, name: str) -> float:
    """The value (Pa) of pressure ``name`` as the message shows it, whatever its unit."""
    m = re.search(rf"\b{name} = (-?[0-9.]+(?:e[-+]?[0-9]+)?) ?(MPa|kPa|bar|Pa)\b", msg)
    assert m, f"message does not show {name} with a pressure unit: {msg!r}"
    return float(m.group(1)) * _UNITS[m.group(2)]


@pytest.mark.parametrize("name,value", [("P1", -1.5e5), ("P2", -2.5e5), ("P1", 1.2e8),
                                        ("P2", 3.0e9), ("P1", -1e300)])
def test_pressure_out_of_range_names_time_and_state(name: str, value: float) -> None:
    X, t = _states()
    X[NAMES.index(name), 4] = value
    msg = _message(X, t)
    assert "t = 0.0040 s" in msg, msg
    assert _shown_pressure(msg, name) == pytest.approx(value, rel=1e-3), msg


@pytest.mark.parametrize("value", [-1.01335e5, 1.00001e8])  # just beyond P_MIN, P_MAX
def test_reported_pressure_is_visibly_outside_the_range(value: float) -> None:
    X, t = _states()
    X[NAMES.index("P1"), 2] = value
    msg = _message(X, t)
    shown = _shown_pressure(msg, "P1")
    assert not (P_MIN <= shown <= P_MAX), (
        f"the message shows a value inside the allowed range (too few digits): {msg!r}")


def test_the_first_violation_is_reported() -> None:
    X, t = _states()
    X[NAMES.index("P2"), 8] = np.nan
    X[NAMES.index("P1"), 5] = -2e5
    X[NAMES.index("qd"), 5] = np.inf  # same time, earlier state in the vector
    msg = _message(X, t + 1.0)
    assert "t = 1.0050 s" in msg and "qd = inf" in msg, msg


# --------------------------------------------------------------------------------------
# Runs that diverge
# --------------------------------------------------------------------------------------


def _failure(msg: str) -> tuple[float, str, float]:
    """Time (s), pressure name and shown value (Pa) of a divergence message."""
    m = re.search(r"t = ([0-9.]+) s: (P1|P2) = ", msg)
    assert m, msg
    return float(m.group(1)), m.group(2), _shown_pressure(msg, m.group(2))


#: Full opening up, then everything shut at 0.3 s (the boom at 3 rad/s).
SLAM = CommandSchedule((0.0, 0.3), ((0, 10.0, 0, 0, 10.0), (0, 0, 0, 0, 0)))


def test_slamming_the_valves_shut_at_speed_stops_the_run(rig: Rig) -> None:
    # full opening up, then everything shut at 0.3 s: without anti-cavitation check
    # valves (G = 0) the head chamber is pulled below vacuum. This is physics (the model
    # has no cavitation), so the scipy reference stops there too.
    rig = dataclasses.replace(rig, check_valves=CheckValves(G=0.0))
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    sched = SLAM
    eng = Engine(plant, OpenLoopController(sched), pp)
    x0 = plant.initial_state(-0.3, pp)
    with pytest.raises(NumericalError) as info:
        eng.run(x0, 1.0, pp)
    t_fail, name, value = _failure(str(info.value))
    assert 0.3 < t_fail < 0.4, info.value  # right after the slam, not before
    assert value < P_MIN, info.value
    with pytest.raises(NumericalError) as info_ref:
        simulate_reference(eng, x0, 0.4, pp)
    t_ref, name_ref, _ = _failure(str(info_ref.value))
    assert name_ref == name and abs(t_ref - t_fail) <= 2e-3, (info.value, info_ref.value)


def test_check_valves_keep_the_slammed_chamber_above_the_floor(rig: Rig) -> None:
    """The same slam with the rig's check valves: tank oil fills the expanding head
    chamber, which stays on the check valve's law P1 = Pt - P_crack - Qc1 / G and above
    the guard's -1 bar; the run completes and the reference agrees."""
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    eng = Engine(plant, OpenLoopController(SLAM), pp)
    x0 = plant.initial_state(-0.3, pp)
    f = eng.run(x0, 0.6, pp).frame  # the guard would raise below -1 bar
    cv, Pt = rig.check_valves, rig.supply.Pt
    assert f.P1.min() > P_MIN and f.Qc1.max() > 5e-4, (f.P1.min(), f.Qc1.max())
    flowing = f.Qc1 > 0
    assert flowing.sum() > 20 and (f.t[flowing] > 0.3).all()
    np.testing.assert_allclose(f.P1[flowing], Pt - cv.P_crack - f.Qc1[flowing] / cv.G,
                               rtol=1e-9)
    assert (f.P1[~flowing] >= Pt - cv.P_crack - 1e-6).all()
    # while the head chamber fills from tank its oil comes from there, the supply is shut
    assert (f.Qs[f.t > 0.31] == 0).all()
    ref = simulate_reference(eng, x0, 0.4, pp).frame
    n = len(ref)
    assert np.abs(f.P1[:n] - ref.P1).max() < 1e-3 * rig.supply.Ps
    assert np.abs(f.q[:n] - ref.q).max() < 1e-5


def test_huge_valve_gain_makes_the_fixed_step_engine_diverge(rig: Rig) -> None:
    # 1e4 times the flow gain: the chamber dynamics are far too stiff for RK4 at 0.1 ms
    # (a numerical, not a physical, divergence; the guard must catch it within a chunk)
    valves = tuple(dataclasses.replace(v, K=tuple(1e4 * k for k in v.K)) for v in rig.valves)
    wild = dataclasses.replace(rig, valves=valves)
    plant = make_plant("programmable")
    pp = PlantParams(wild)
    sched = CommandSchedule((0.0,), ((0, 10.0, 0, 0, 10.0),))
    eng = Engine(plant, OpenLoopController(sched), pp)
    x0 = plant.initial_state(-0.3, pp)
    with pytest.raises(NumericalError, match=r"diverged at t = 0\.0\d+ s: (P1|P2) = "):
        eng.run(x0, 1.0, pp)

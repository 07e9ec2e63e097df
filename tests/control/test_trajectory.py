"""Tests of pvtool.control.trajectory: jerk-limited up-hold-down-hold runs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pvtool.control.trajectory import (
    PRESETS,
    TrajectorySpec,
    evaluate,
    get_trajectory,
    load_trajectory_toml,
    move_duration,
    move_profile,
    moving_intervals,
    save_trajectory_toml,
    switch_times,
)
from pvtool.errors import InputError

DATA = Path(__file__).resolve().parents[2] / "data" / "trajectories"
REL = 1e-9  # relative tolerance on the limits


# --------------------------------------------------------------------------------------
# Helpers: the properties every run must have
# --------------------------------------------------------------------------------------


def _grid(spec: TrajectorySpec, n: int = 20001) -> np.ndarray:
    """Uniform grid over [0, t_end] plus every switch time and its close neighbours."""
    sw = switch_times(spec)
    delta = 1e-9 * (1.0 + spec.t_end)
    t = np.concatenate([np.linspace(0.0, spec.t_end, n), sw, sw - delta, sw + delta])
    return np.unique(np.clip(t, 0.0, spec.t_end))


def check_limits(spec: TrajectorySpec) -> None:
    s = evaluate(spec, _grid(spec))
    assert np.all(np.abs(s.qd_d) <= spec.vmax * (1 + REL) + 1e-15)
    assert np.all(np.abs(s.qdd_d) <= spec.amax * (1 + REL) + 1e-15)
    assert np.all(np.abs(s.qddd_d) <= spec.jmax * (1 + REL))
    # Jerk is either 0 or +-jmax (piecewise constant).
    assert np.all(np.isin(np.abs(s.qddd_d), [0.0, spec.jmax]))
    # No overshoot: q stays between the two hold angles, the velocity keeps its sign.
    lo, hi = sorted((spec.q0, spec.q0 + spec.dq))
    tol = 1e-12 * (1 + abs(spec.q0) + abs(spec.dq))
    assert np.all(s.q_d >= lo - tol) and np.all(s.q_d <= hi + tol)
    (r0, r1), (l0, l1) = moving_intervals(spec)
    up = (s.t >= r0) & (s.t <= r1)
    down = (s.t >= l0) & (s.t <= l1)
    vtol = 1e-12 * spec.vmax
    assert np.all(np.sign(spec.dq) * s.qd_d[up] >= -vtol)
    assert np.all(np.sign(spec.dq) * s.qd_d[down] <= vtol)


def check_continuity(spec: TrajectorySpec) -> None:
    t = _grid(spec)
    s = evaluate(spec, t)
    # Time resolution of float64 times: a jerk switch is only located to a few ulps of t.
    dt = np.diff(t) + 4 * np.finfo(float).eps * (1.0 + spec.t_end)
    scale = 1 + abs(spec.q0) + abs(spec.dq)
    assert np.all(np.abs(np.diff(s.q_d)) <= spec.vmax * dt * (1 + 1e-6) + 1e-13 * scale)
    assert np.all(np.abs(np.diff(s.qd_d)) <= spec.amax * dt * (1 + 1e-6) + 1e-13 * spec.vmax)
    assert np.all(np.abs(np.diff(s.qdd_d)) <= spec.jmax * dt * (1 + 1e-6) + 1e-12 * spec.amax)


def check_endpoints(spec: TrajectorySpec) -> None:
    (r0, r1), (l0, l1) = moving_intervals(spec)
    q_top = spec.q0 + spec.dq
    hold_start = np.linspace(0.0, r0, 101)
    hold_top = np.linspace(r1, spec.t_down, 101)
    hold_end = np.linspace(l1, spec.t_end, 101)
    for times, q_hold in ((hold_start, spec.q0), (hold_top, q_top), (hold_end, spec.q0)):
        s = evaluate(spec, times)
        assert np.all(s.q_d == q_hold)  # exactly
        assert np.all(s.qd_d == 0.0)
        assert np.all(s.qdd_d == 0.0)
        # The jerk is right-continuous: the next move's jerk starts at the hold's end.
        assert np.all(s.qddd_d[times < times[-1]] == 0.0)
    # Ends of the run, and clamping outside [0, t_end].
    s = evaluate(spec, np.array([-5.0, 0.0, spec.t_end, spec.t_end + 7.0]))
    assert np.all(s.q_d == spec.q0)
    assert np.all(s.qd_d == 0.0) and np.all(s.qdd_d == 0.0)


def _central(spec: TrajectorySpec, t: np.ndarray, h: float, attr: str) -> np.ndarray:
    tp, tm = t + h, t - h
    return (getattr(evaluate(spec, tp), attr) - getattr(evaluate(spec, tm), attr)) / (tp - tm)


def check_derivatives(spec: TrajectorySpec, n: int = 4001) -> None:
    h = 1e-6 * (1.0 + spec.t_end)
    t = np.linspace(h, spec.t_end - h, n)
    s = evaluate(spec, t)
    scale = 1 + abs(spec.q0) + abs(spec.dq)
    # q is C^2 with |q'''| <= jmax: central difference error <= jmax h^2 / 6 (+ rounding).
    np.testing.assert_allclose(
        _central(spec, t, h, "q_d"), s.qd_d, rtol=0, atol=spec.jmax * h * h + 1e-8 * scale
    )
    # qd is C^1 with qdd Lipschitz (constant jmax): error <= jmax h / 2.
    np.testing.assert_allclose(
        _central(spec, t, h, "qd_d"), s.qdd_d, rtol=0, atol=spec.jmax * h + 1e-8 * spec.vmax
    )
    # qdd is piecewise linear: exact away from the jerk switches.
    sw = switch_times(spec)
    dist = np.min(np.abs(t[:, None] - sw[None, :]), axis=1)
    away = dist > 2 * h
    assert away.sum() > n // 2
    np.testing.assert_allclose(
        _central(spec, t[away], h, "qdd_d"),
        s.qddd_d[away],
        rtol=0,
        atol=1e-6 * spec.jmax + 1e-6 * spec.amax,
    )


def check_peaks(spec: TrajectorySpec) -> None:
    prof = spec.profile
    assert prof.v_peak <= spec.vmax * (1 + REL)
    assert prof.a_peak <= spec.amax * (1 + REL)
    if prof.t_cruise > 0:
        assert prof.v_peak == pytest.approx(spec.vmax, rel=1e-12)
    if prof.t_acc > 0:
        assert prof.a_peak == pytest.approx(spec.amax, rel=1e-12)
    # Time-optimal shape: a limit that is not reached is because the move is too short.
    if prof.v_peak < spec.vmax * (1 - 1e-9):
        assert prof.t_cruise == 0
    r0, r1 = moving_intervals(spec)[0]
    s = evaluate(spec, np.array([0.5 * (r0 + r1), r0 + prof.t_jerk]))
    assert abs(s.qd_d[0]) == pytest.approx(prof.v_peak, rel=1e-9, abs=1e-15)
    assert abs(s.qdd_d[1]) == pytest.approx(prof.a_peak, rel=1e-9, abs=1e-15)
    # Move duration consistent with the segment durations.
    assert move_duration(spec) == pytest.approx(
        4 * prof.t_jerk + 2 * prof.t_acc + prof.t_cruise, rel=1e-14
    )


ALL_CHECKS = (check_limits, check_continuity, check_endpoints, check_derivatives, check_peaks)


# --------------------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------------------


def test_presets_have_the_documented_values() -> None:
    """The presets of docs/control.md, "Trajectories and scenarios"."""
    slow, fast = PRESETS["slow"], PRESETS["fast"]
    assert (slow.name, slow.q0, slow.dq) == ("slow", -0.2, 0.3)
    assert (slow.vmax, slow.amax, slow.jmax) == (0.08, 0.2, 2.0)
    assert (slow.t_up, slow.t_down, slow.t_end) == (0.5, 5.0, 12.0)
    assert (fast.name, fast.q0, fast.dq) == ("fast", -0.3, 0.6)
    assert (fast.vmax, fast.amax, fast.jmax) == (1.0, 5.0, 100.0)
    assert (fast.t_up, fast.t_down, fast.t_end) == (0.5, 3.0, 6.0)
    assert set(PRESETS) == {"slow", "fast"}


def test_presets_immutable() -> None:
    with pytest.raises(TypeError):
        PRESETS["mine"] = PRESETS["slow"]  # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        PRESETS["slow"].vmax = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("check", ALL_CHECKS, ids=lambda f: f.__name__)
def test_preset_properties(name: str, check) -> None:
    check(PRESETS[name])


def test_slow_preset_reaches_vmax_and_intervals() -> None:
    spec = PRESETS["slow"]
    prof = spec.profile
    # a^2/j = 0.02 < vmax and the move is long: both limits are reached.
    assert prof.t_jerk == pytest.approx(0.1)
    assert prof.t_acc == pytest.approx(0.3)
    assert prof.t_cruise == pytest.approx(3.25)
    assert prof.v_peak == pytest.approx(0.08, rel=1e-12)
    t = np.linspace(0.0, spec.t_end, 120001)
    s = evaluate(spec, t)
    assert s.qd_d.max() == pytest.approx(0.08, rel=1e-12)
    assert s.qd_d.min() == pytest.approx(-0.08, rel=1e-12)
    assert np.abs(s.qdd_d).max() == pytest.approx(0.2, rel=1e-12)
    intervals = moving_intervals(spec)
    assert len(intervals) == 2
    np.testing.assert_allclose(intervals, [(0.5, 4.75), (5.0, 9.25)], rtol=0, atol=1e-12)
    # Moving exactly inside the intervals, holding outside.
    moving = (s.qd_d != 0) | (s.qdd_d != 0)
    inside = np.zeros_like(moving)
    for a, b in intervals:
        inside |= (t > a) & (t < b)
    assert np.all(moving == inside)


def test_fast_preset_intervals() -> None:
    spec = PRESETS["fast"]
    np.testing.assert_allclose(
        moving_intervals(spec), [(0.5, 1.35), (3.0, 3.85)], rtol=0, atol=1e-12
    )
    assert spec.profile.v_peak == pytest.approx(1.0, rel=1e-12)
    assert spec.profile.a_peak == pytest.approx(5.0, rel=1e-12)


# --------------------------------------------------------------------------------------
# Profile regimes and random specs
# --------------------------------------------------------------------------------------


def _spec_for(dq, vmax, amax, jmax, q0=0.0, t_up=0.3, hold1=0.7, hold2=0.4) -> TrajectorySpec:
    duration = move_profile(abs(dq), vmax, amax, jmax).duration
    t_down = t_up + duration + hold1
    return TrajectorySpec(
        name="test", q0=q0, dq=dq, vmax=vmax, amax=amax, jmax=jmax,
        t_up=t_up, t_down=t_down, t_end=t_down + duration + hold2,
    )  # fmt: skip


REGIMES = {
    # dq, vmax, amax, jmax -> (vmax reached, amax reached)
    "both_reached": ((0.3, 0.08, 0.2, 2.0), (True, True)),
    "vmax_only": ((0.5, 0.1, 5.0, 2.0), (True, False)),  # v j = 0.2 < a^2 = 25
    "amax_only": ((0.05, 1.0, 0.2, 2.0), (False, True)),  # d >= 2 a^3 / j^2 = 0.004
    "neither": ((0.002, 1.0, 0.2, 2.0), (False, False)),  # d < 0.004
    "negative_move": ((-0.4, 0.3, 0.5, 3.0), (True, True)),
}


@pytest.mark.parametrize("case", sorted(REGIMES))
def test_profile_regimes(case: str) -> None:
    (dq, vmax, amax, jmax), (v_reached, a_reached) = REGIMES[case]
    spec = _spec_for(dq, vmax, amax, jmax)
    prof = spec.profile
    assert (prof.v_peak == pytest.approx(vmax, rel=1e-12)) is v_reached
    assert (prof.a_peak == pytest.approx(amax, rel=1e-12)) is a_reached
    assert (prof.t_cruise > 0) is v_reached
    assert (prof.t_acc > 0) is a_reached
    if not v_reached and not a_reached:
        assert prof.t_jerk == pytest.approx((abs(dq) / (2 * jmax)) ** (1 / 3), rel=1e-12)
        assert prof.v_peak == pytest.approx(jmax * prof.t_jerk**2, rel=1e-12)
    for check in ALL_CHECKS:
        check(spec)


def test_negative_move_goes_down_first() -> None:
    spec = _spec_for(-0.4, 0.3, 0.5, 3.0, q0=0.2)
    (r0, r1), _ = moving_intervals(spec)
    s = evaluate(spec, np.array([0.5 * (r0 + r1), spec.t_down]))
    assert s.qd_d[0] < 0
    assert s.q_d[1] == 0.2 - 0.4


def test_move_profile_distance_integrates() -> None:
    for (dq, vmax, amax, jmax), _ in REGIMES.values():
        spec = _spec_for(dq, vmax, amax, jmax)
        r1 = moving_intervals(spec)[0][1]
        # Just before the end of the raise the angle is already at the target.
        s = evaluate(spec, np.array([r1 - 1e-9]))
        assert s.q_d[0] == pytest.approx(spec.q0 + dq, abs=1e-12)


@pytest.mark.parametrize(
    ("vmax", "amax", "jmax"),
    [(0.08, 0.2, 2.0), (1.0, 5.0, 100.0), (0.1, 5.0, 2.0), (1.0, 0.2, 2.0)],
)
def test_profile_continuous_across_regimes(vmax: float, amax: float, jmax: float) -> None:
    # Boundaries: vmax just reached (d = vmax t1) and amax just reached (d = 2 a^3 / j^2).
    if vmax * jmax >= amax**2:
        t1 = vmax / amax + amax / jmax
    else:
        t1 = 2 * math.sqrt(vmax / jmax)
    for d_edge in (vmax * t1, 2 * amax**3 / jmax**2):
        below = move_profile(d_edge * (1 - 1e-9), vmax, amax, jmax)
        above = move_profile(d_edge * (1 + 1e-9), vmax, amax, jmax)
        assert below.duration == pytest.approx(above.duration, rel=1e-6)
        assert below.v_peak == pytest.approx(above.v_peak, rel=1e-6)
        assert below.a_peak == pytest.approx(above.a_peak, rel=1e-6)
    d = np.geomspace(1e-5, 10.0, 400)
    durations = [move_profile(x, vmax, amax, jmax).duration for x in d]
    assert np.all(np.diff(durations) > 0)


@st.composite
def specs(draw) -> TrajectorySpec:
    vmax = 10 ** draw(st.floats(-2.0, 0.7))
    amax = 10 ** draw(st.floats(-1.3, 1.7))
    jmax = 10 ** draw(st.floats(-0.3, 3.3))
    dq = 10 ** draw(st.floats(-3.0, 0.2)) * draw(st.sampled_from([1.0, -1.0]))
    q0 = draw(st.floats(-0.6, 0.6))
    t_up = draw(st.floats(0.0, 2.0))
    hold1 = draw(st.floats(0.0, 3.0))
    hold2 = draw(st.floats(0.0, 3.0))
    return _spec_for(dq, vmax, amax, jmax, q0=q0, t_up=t_up, hold1=hold1, hold2=hold2)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=specs())
def test_random_specs(spec: TrajectorySpec) -> None:
    for check in ALL_CHECKS:
        check(spec)


# --------------------------------------------------------------------------------------
# evaluate() interface
# --------------------------------------------------------------------------------------


def test_evaluate_shapes() -> None:
    spec = PRESETS["fast"]
    s0 = evaluate(spec, 1.0)
    assert s0.q_d.shape == () and s0.qddd_d.shape == ()
    t = np.linspace(0, 6, 12).reshape(3, 4)
    s = evaluate(spec, t)
    for arr in (s.q_d, s.qd_d, s.qdd_d, s.qddd_d):
        assert arr.shape == (3, 4)
    flat = evaluate(spec, t.ravel())
    np.testing.assert_array_equal(s.q_d.ravel(), flat.q_d)
    with pytest.raises(ValueError):
        evaluate(spec, np.array([0.0, np.nan]))


def test_evaluate_list_input() -> None:
    s = evaluate(PRESETS["slow"], [0.0, 2.0])
    assert s.q_d[0] == -0.2
    assert s.qd_d[1] == pytest.approx(0.08)


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


def _fields(**changes) -> dict:
    base = dataclasses.asdict(PRESETS["slow"])
    base.update(changes)
    return base


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"t_down": 4.7}, "t_down"),  # raise ends at 4.75 s
        ({"t_up": 1.0, "t_down": 5.0}, "t_down"),
        ({"t_end": 9.0}, "t_end"),  # lowering ends at 9.25 s
        ({"vmax": 0.0}, "vmax"),
        ({"amax": -1.0}, "amax"),
        ({"jmax": 0.0}, "jmax"),
        ({"t_up": -0.1}, "t_up"),
        ({"dq": 0.0}, "dq"),
        ({"q0": math.nan}, "q0"),
        ({"vmax": math.inf}, "vmax"),
        ({"vmax": "fast"}, "vmax"),
        ({"amax": True}, "amax"),
        ({"name": ""}, "name"),
        ({"name": 3}, "name"),
    ],
)
def test_invalid_spec(changes: dict, field: str) -> None:
    with pytest.raises(InputError) as info:
        TrajectorySpec(**_fields(**changes))
    msg = str(info.value)
    assert field in msg
    assert "\n" not in msg


def test_raise_may_end_exactly_at_t_down() -> None:
    spec = TrajectorySpec(**_fields(t_down=4.75, t_end=9.25))
    assert moving_intervals(spec)[0][1] <= spec.t_down
    check_continuity(spec)


def test_ints_are_coerced_to_float() -> None:
    spec = TrajectorySpec(**_fields(t_end=12, jmax=2))
    assert isinstance(spec.t_end, float) and isinstance(spec.jmax, float)
    assert spec == PRESETS["slow"]


# --------------------------------------------------------------------------------------
# TOML
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_toml_round_trip_presets(name: str, tmp_path: Path) -> None:
    path = tmp_path / f"{name}.toml"
    save_trajectory_toml(PRESETS[name], path)
    assert load_trajectory_toml(path) == PRESETS[name]
    assert get_trajectory(str(path)) == PRESETS[name]
    assert get_trajectory(path) == PRESETS[name]


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(spec=specs())
def test_toml_round_trip_random(spec: TrajectorySpec, tmp_path: Path) -> None:
    path = tmp_path / "random.toml"
    save_trajectory_toml(spec, path)
    assert load_trajectory_toml(path) == spec


def test_save_refuses_overwrite_without_force(tmp_path: Path) -> None:
    path = tmp_path / "t.toml"
    save_trajectory_toml(PRESETS["slow"], path)
    with pytest.raises(InputError, match="exists"):
        save_trajectory_toml(PRESETS["fast"], path, force=False)
    assert load_trajectory_toml(path) == PRESETS["slow"]


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_example_files_reproduce_presets(name: str) -> None:
    assert load_trajectory_toml(DATA / f"{name}.toml") == PRESETS[name]


def test_get_trajectory_by_name() -> None:
    assert get_trajectory("slow") is PRESETS["slow"]
    assert get_trajectory("fast") is PRESETS["fast"]
    with pytest.raises(InputError, match="medium"):
        get_trajectory("medium")


GOOD = """\
[trajectory]
name = "mine"
q0 = -0.2
dq = 0.3
vmax = 0.08
amax = 0.2
jmax = 2
t_up = 0.5
t_down = 5.0
t_end = 12.0
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "user.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_load_good_user_file(tmp_path: Path) -> None:
    spec = load_trajectory_toml(_write(tmp_path, GOOD))
    assert spec.name == "mine"
    assert spec.jmax == 2.0 and isinstance(spec.jmax, float)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (GOOD.replace("vmax = 0.08\n", ""), "vmax"),  # missing key
        (GOOD.replace('name = "mine"\n', ""), "name"),
        (GOOD + "vmin = 0.01\n", "vmin"),  # unknown key
        (GOOD.replace("vmax = 0.08", 'vmax = "0.08"'), "vmax"),  # wrong type
        (GOOD.replace("amax = 0.2", "amax = true"), "amax"),
        (GOOD.replace("t_up = 0.5", "t_up = [0.5]"), "t_up"),
        (GOOD.replace('name = "mine"', "name = 7"), "name"),
        (GOOD.replace("t_down = 5.0", "t_down = 4.0"), "t_down"),  # invalid spec
        (GOOD.replace("[trajectory]", "[trajectories]"), "trajectories"),  # unknown table
        (GOOD + "\n[extra]\nx = 1\n", "extra"),
        ("title = 'x'\n", "title"),
        ("", "trajectory"),  # missing table
        ("trajectory = 3\n", "trajectory"),
    ],
)
def test_toml_key_errors(tmp_path: Path, text: str, key: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_trajectory_toml(path)
    msg = str(info.value)
    assert str(path) in msg
    assert repr(key) in msg or key in msg
    assert "\n" not in msg


def test_toml_missing_key_names_key_exactly(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD.replace("jmax = 2\n", ""))
    with pytest.raises(InputError, match=r"missing key 'jmax'"):
        load_trajectory_toml(path)


def test_toml_unknown_key_names_key_exactly(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD + "speed = 1.0\n")
    with pytest.raises(InputError, match=r"unknown key 'speed'"):
        load_trajectory_toml(path)


def test_toml_bad_files(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(InputError) as info:
        load_trajectory_toml(missing)
    assert str(missing) in str(info.value)
    with pytest.raises(InputError, match="nope.toml"):
        get_trajectory(str(missing))
    bad = _write(tmp_path, "[trajectory\nname = 'x'\n")
    with pytest.raises(InputError) as info:
        load_trajectory_toml(bad)
    assert str(bad) in str(info.value) and "TOML" in str(info.value)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="bin.toml"):
        load_trajectory_toml(binary)
    with pytest.raises(InputError, match=str(tmp_path.name)):
        load_trajectory_toml(tmp_path)  # a directory

"""Plant input schedules (pvtool.sim.schedule): the text form, errors naming the option,
sampling at period starts (step and linear), and the engine's plant input rows."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.errors import InputError
from pvtool.model.params import Arm
from pvtool.sim.schedule import PlantSchedule, Schedule, parse_schedule

ARM = Arm(Jc=80.0, Gc0=603.0, le=2.0, psi=0.0, Df=80.0, g=9.81)


def _payload(text: str) -> Schedule:
    return parse_schedule(text, "--payload", "step", unit="kg", nonnegative=True)


def _torque(text: str) -> Schedule:
    return parse_schedule(text, "--disturbance", "linear", unit="N m")


def test_a_number_is_a_constant() -> None:
    s = _payload("25")
    assert s == Schedule((0.0,), (25.0,), "step") and s.is_constant and s.initial == 25.0
    assert s.text == "25" and s.label("kg") == "25kg"
    assert np.array_equal(s.at(np.array([0.0, 3.0, 100.0])), [25.0, 25.0, 25.0])
    assert _torque("-300.5").values == (-300.5,)


def test_points_and_their_text_round_trip() -> None:
    s = _payload("0@0, 25@4.8")
    assert s.times == (0.0, 4.8) and s.values == (0.0, 25.0) and not s.is_constant
    assert s.text == "0@0,25@4.8" and _payload(s.text) == s
    assert s.label("kg") == "0kg@0s+25kg@4.8s"
    assert s.describe("kg") == "0 kg from 0 s, 25 kg from 4.8 s"


def test_step_schedule_applies_from_the_first_period_at_or_after_its_time() -> None:
    s = _payload("0@0,25@4.8")
    t = np.arange(12000) * 1e-3  # period starts as the engine makes them
    m = s.at(t)
    k = int(np.flatnonzero(m == 25.0)[0])
    assert k == 4800 and (m[:4800] == 0.0).all() and (m[4800:] == 25.0).all()
    # a time between period starts: from the next start on
    assert np.flatnonzero(_payload("0@0,25@0.0105").at(t) > 0)[0] == 11


def test_linear_schedule_interpolates_and_holds_the_last_value() -> None:
    s = _torque("0@0,0@1,900@3")
    t = np.array([0.0, 0.5, 1.0, 2.0, 2.5, 3.0, 7.0])
    assert np.allclose(s.at(t), [0, 0, 0, 450, 675, 900, 900])


@pytest.mark.parametrize("text,needle", [
    ("", "not a number"),
    ("abc", "'abc' is not a number"),
    ("-1", "negative"),
    ("0@0,-5@2", "negative"),
    ("25@3", "first point must be at 0 s"),
    ("0@0,25@4.8,20@4", "times must increase"),
    ("0@0,25@0", "times must increase"),
    ("0@0,25", "value@time"),
    ("0@0,25@x", "time 'x' is not a number"),
    ("inf", "not finite"),
    ("0@0,1@nan", "not finite"),
])
def test_bad_payload_text_is_one_line_naming_the_option(text: str, needle: str) -> None:
    with pytest.raises(InputError) as info:
        _payload(text)
    msg = str(info.value)
    assert msg.startswith(f"--payload {text}") and needle in msg and "\n" not in msg, msg


def test_negative_torques_are_fine_and_named_on_error() -> None:
    assert _torque("0@0,-900@2").values == (0.0, -900.0)
    with pytest.raises(InputError, match=r"^--disturbance 0@0,1@1,2@1: times must increase"):
        _torque("0@0,1@1,2@1")


def test_plant_input_rows_and_the_picked_up_payload() -> None:
    sched = PlantSchedule(_payload("0@0,25@0.003,10@0.006"), _torque("0@0,100@0.01"))
    t = np.arange(10) * 1e-3
    rows = sched.inputs(t, ARM)
    assert rows.shape == (3, 10)
    assert np.array_equal(rows[0], [0, 0, 0, 25, 25, 25, 10, 10, 10, 10])
    assert np.allclose(rows[1], 1e4 * t)
    # picked up at rest in the world: M(0) qd- = M(25) qd+; set down: qd continuous
    M0, M25 = ARM.Jc, ARM.Jc + 25.0 * ARM.le**2
    expected = np.ones(10)
    expected[3] = M0 / M25
    assert np.allclose(rows[2], expected, rtol=1e-15)
    const = PlantSchedule.constant(25.0, -50.0).inputs(t, ARM)
    assert (const[0] == 25.0).all() and (const[1] == -50.0).all() and (const[2] == 1.0).all()

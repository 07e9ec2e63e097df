"""Working-mode selection: one test per row of Tables 1 and 2, hysteresis, SX = floats."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from pvtool.control.modes import (
    MODE_NAMES,
    R1,
    R2,
    R3,
    T1,
    T2,
    T3,
    T4,
    T5,
    T6,
    ModeInputs,
    ModeThresholds,
    mode_name,
    select_mode,
)

TH = ModeThresholds()
UP, DOWN = 0.01, -0.01  # desired cylinder velocity, m/s (well outside the thresholds)
LOAD_POS, LOAD_NEG = 3000.0, -3000.0  # P_Lda, N
P_HI, P_LO = 2.0e6, 2.0e5  # Pa
#: Time in the previous mode past the dwell and short of a stall (s).
AGE = 2.0 * TH.dwell
#: A position error (m) that leaves R3 (beyond the stall band and its hysteresis).
OUT = 1.5 * (TH.eps_stall + TH.eps_hi - TH.eps_lo)


def test_mode_names_and_ids():
    assert MODE_NAMES == ("T1", "T2", "T3", "T4", "T5", "T6", "R1", "R2", "R3")
    assert (T1, T2, T3, T4, T5, T6, R1, R2, R3) == tuple(range(1, 10))
    assert mode_name(7) == "R1"


# ---------------------------------------------------------------- Table 1 (tracking)
# Each row from a previous mode that carries no memory of the condition (R3).


def test_table1_T1_raise_positive_load():
    assert select_mode(R3, ModeInputs(UP, LOAD_POS, P_HI, P_LO, 0.0), TH) == T1


def test_table1_T2_raise_negative_load():
    assert select_mode(R3, ModeInputs(UP, LOAD_NEG, P_LO, P_HI, 0.0), TH) == T2


def test_table1_T3_lower_positive_load_P1_above_P2():
    assert select_mode(R3, ModeInputs(DOWN, LOAD_POS, P_HI, P_LO, 0.0), TH) == T3


def test_table1_T4_lower_positive_load_P1_not_above_P2():
    assert select_mode(R3, ModeInputs(DOWN, LOAD_POS, P_LO, P_HI, 0.0), TH) == T4
    # P1 = P2 exactly (the table's "<="), entered from a mode without P1/P2 memory
    assert select_mode(R3, ModeInputs(DOWN, LOAD_POS, P_LO, P_LO, 0.0), TH) == T4


def test_table1_T5_lower_negative_load():
    assert select_mode(R3, ModeInputs(DOWN, LOAD_NEG, P_HI, P_LO, 0.0), TH) == T5
    assert select_mode(R3, ModeInputs(DOWN, LOAD_NEG, P_LO, P_HI, 0.0), TH) == T5


def test_sign_of_velocity_works_as_input():
    """A sign (+1/-1) works in place of the velocity (thresholds are well below 1)."""
    assert select_mode(R3, ModeInputs(1.0, LOAD_POS, P_HI, P_LO, 0.0), TH) == T1
    assert select_mode(R3, ModeInputs(-1.0, LOAD_POS, P_HI, P_LO, 0.0), TH) == T3
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0), TH) == R3


# -------------------------------------------------------------- Table 2 (regulation)


def test_table2_R1_above_target():
    x_err = OUT
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, x_err), TH) == R1
    assert select_mode(T3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, x_err), TH) == R1


def test_table2_R2_below_target():
    x_err = -OUT
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, x_err), TH) == R2
    assert select_mode(T1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, x_err), TH) == R2


def test_table2_R3_otherwise():
    for x_err in (0.0, 0.5 * TH.eps_lo, -0.5 * TH.eps_lo):
        for prev in (T1, T3, R1, R2, R3):
            assert select_mode(prev, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, x_err), TH) == R3


# -------------------------------------------------------------------- hysteresis


def test_velocity_hysteresis():
    v = 0.5 * (TH.v_on + TH.v_off)  # inside the band
    assert select_mode(T1, ModeInputs(v, LOAD_POS, P_HI, P_LO, 0.0), TH) == T1  # keeps moving
    assert select_mode(R3, ModeInputs(v, LOAD_POS, P_HI, P_LO, 0.0), TH) == R3  # does not start
    assert select_mode(T3, ModeInputs(-v, LOAD_POS, P_HI, P_LO, 0.0), TH) == T3
    assert select_mode(R3, ModeInputs(-v, LOAD_POS, P_HI, P_LO, 0.0), TH) == R3
    below = 0.5 * TH.v_off
    assert select_mode(T1, ModeInputs(below, LOAD_POS, P_HI, P_LO, 0.0), TH) == R3  # move ended


def test_load_sign_hysteresis():
    inside = 0.5 * TH.F_band
    assert select_mode(T1, ModeInputs(UP, -inside, P_HI, P_LO, 0.0), TH) == T1
    assert select_mode(T2, ModeInputs(UP, inside, P_HI, P_LO, 0.0), TH) == T2
    assert select_mode(T3, ModeInputs(DOWN, -inside, P_HI, P_LO, 0.0), TH) == T3
    assert select_mode(T5, ModeInputs(DOWN, inside, P_HI, P_LO, 0.0), TH) == T5
    outside = 2.0 * TH.F_band
    assert select_mode(T1, ModeInputs(UP, -outside, P_HI, P_LO, 0.0), TH) == T2
    assert select_mode(T2, ModeInputs(UP, outside, P_HI, P_LO, 0.0), TH) == T1
    assert select_mode(T3, ModeInputs(DOWN, -outside, P_HI, P_LO, 0.0), TH) == T5


def test_pressure_hysteresis_T3_T4():
    P2 = 1.0e6
    inside = 0.5 * TH.dP_band
    assert select_mode(T3, ModeInputs(DOWN, LOAD_POS, P2 - inside, P2, 0.0), TH) == T3
    assert select_mode(T4, ModeInputs(DOWN, LOAD_POS, P2 + inside, P2, 0.0), TH) == T4
    outside = 2.0 * TH.dP_band
    assert select_mode(T3, ModeInputs(DOWN, LOAD_POS, P2 - outside, P2, 0.0), TH) == T4
    assert select_mode(T4, ModeInputs(DOWN, LOAD_POS, P2 + outside, P2, 0.0), TH) == T3


def test_position_hysteresis_R3():
    band = 0.5 * (TH.eps_lo + TH.eps_hi)
    # R3 is left only beyond eps_hi ...
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, band), TH) == R3
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, -band), TH) == R3
    # ... and R1/R2 are kept down to eps_lo.
    assert select_mode(R1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, band, age=AGE), TH) == R1
    assert select_mode(R2, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, -band, age=AGE), TH) == R2
    # Coming from tracking, eps_lo decides.
    assert select_mode(T1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, band), TH) == R1


def test_R3_entered_only_at_rest():
    moving = 2.0 * TH.v_rest
    assert select_mode(R1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, x_vel=moving, age=AGE),
                       TH) == R1
    assert select_mode(R2, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, x_vel=-moving,
                                      age=AGE), TH) == R2
    assert select_mode(T3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, x_vel=-moving), TH) == R2
    slow = 0.1 * TH.v_rest
    assert select_mode(R1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, x_vel=slow), TH) == R3
    # once in R3, motion alone does not reopen the valves
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, x_vel=moving), TH) == R3


def test_R1_R2_swap_on_the_side_of_the_error_with_hysteresis():
    beyond, inside = 1.5 * TH.eps_hi, 0.5 * (TH.eps_lo + TH.eps_hi)
    moving = 2.0 * TH.v_rest
    for prev, e, want in ((R1, -beyond, R2), (R2, beyond, R1), (R1, -inside, R1),
                          (R2, inside, R2)):
        inp = ModeInputs(0.0, LOAD_POS, P_HI, P_LO, e, moving, age=AGE)
        assert select_mode(prev, inp, TH) == want


def test_dwell_holds_the_previous_mode():
    young = ModeInputs(UP, LOAD_POS, P_HI, P_LO, 0.0, age=0.5 * TH.dwell)
    assert select_mode(R3, young, TH) == R3
    old = ModeInputs(UP, LOAD_POS, P_HI, P_LO, 0.0, age=2.0 * TH.dwell)
    assert select_mode(R3, old, TH) == T1


def test_R3_settles_before_regulation_reopens_but_a_move_starts_at_once():
    off = 2.0 * (TH.eps_stall + TH.eps_hi)
    early = ModeInputs(0.0, LOAD_POS, P_HI, P_LO, off, age=0.5 * TH.settle)
    assert select_mode(R3, early, TH) == R3
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, off, age=2 * TH.settle),
                       TH) == R1
    assert select_mode(R3, ModeInputs(UP, LOAD_POS, P_HI, P_LO, off,
                                      age=0.5 * TH.settle), TH) == T1


def test_R3_needs_the_boom_not_to_accelerate():
    swinging = ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, age=AGE, accel=2.0 * TH.a_rest)
    assert select_mode(R1, swinging, TH) == R1
    assert select_mode(R1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, 0.0, age=AGE,
                                      accel=0.5 * TH.a_rest), TH) == R3


def test_stalled_regulation_parks_the_boom():
    """At rest inside eps_stall, R1 gives up after stall_time, not before; R3 is left
    only beyond eps_stall plus the band's hysteresis."""
    e = 0.5 * (TH.eps_hi + TH.eps_stall)
    assert select_mode(R1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, e,
                                      age=0.5 * TH.stall_time), TH) == R1
    assert select_mode(R1, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, e,
                                      age=2.0 * TH.stall_time), TH) == R3
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, e), TH) == R3
    out = TH.eps_stall + 2.0 * (TH.eps_hi - TH.eps_lo)
    assert select_mode(R3, ModeInputs(0.0, LOAD_POS, P_HI, P_LO, out), TH) == R1


def test_custom_thresholds_are_used():
    th = ModeThresholds(v_on=0.1, v_off=0.05)
    assert select_mode(R3, ModeInputs(0.01, LOAD_POS, P_HI, P_LO, 0.0), th) == R3
    assert select_mode(R3, ModeInputs(0.2, LOAD_POS, P_HI, P_LO, 0.0), th) == T1


def test_sx_matches_floats_on_a_grid():
    """The SX expression and the float evaluation agree on every combination."""
    s = ca.SX.sym("s", 11)
    expr = select_mode(s[0], ModeInputs(s[1], s[2], s[3], s[4], s[5], x_vel=s[6], age=s[7],
                                        accel=s[8], regen_enter=s[9] > 0.5,
                                        regen_stay=s[10] > 0.5), TH)
    f = ca.Function("sel", [s], [expr])
    grid = itertools.product(
        range(1, len(MODE_NAMES) + 1),
        (UP, 0.5 * (TH.v_on + TH.v_off), 0.0, DOWN),
        (LOAD_POS, 0.5 * TH.F_band, LOAD_NEG),
        (P_HI, P_LO),
        (P_LO, P_HI - 0.5 * TH.dP_band),
        (0.0, 0.5 * (TH.eps_lo + TH.eps_hi), -2.0 * TH.eps_hi),
        (0.0, 2.0 * TH.v_rest),
        (0.0, 0.05, 1.0),
        (0.0, 2.0 * TH.a_rest),
        ((0.0, 0.0), (0.0, 1.0), (1.0, 1.0)),  # T6: (enter, stay)
    )
    n = 0
    for args in grid:
        args = (*args[:9], *args[9])
        expected = select_mode(args[0], ModeInputs(*args[1:6], x_vel=args[6], age=args[7],
                                                   accel=args[8], regen_enter=args[9] > 0.5,
                                                   regen_stay=args[10] > 0.5), TH)
        got = float(f(np.array(args, dtype=float)))
        assert got == expected, args
        assert 1 <= expected <= len(MODE_NAMES)
        n += 1
    assert n > 1000


@pytest.mark.parametrize("prev", range(1, len(MODE_NAMES) + 1))
def test_every_result_is_a_valid_mode(prev):
    rng = np.random.default_rng(prev)
    for _ in range(200):
        args = (rng.normal(0, 1e-3), rng.normal(0, 500), rng.uniform(0, 3e6),
                rng.uniform(0, 3e6), rng.normal(0, 2e-4))
        assert select_mode(prev, ModeInputs(*args), TH) in range(1, len(MODE_NAMES) + 1)


@pytest.mark.parametrize(("prev", "enter", "stay", "expected"), [
    (R3, True, True, T6),    # a raise starts in T6 where it is feasible and cheaper
    (R3, False, True, T1),   # not entered between the way in and the way out
    (T1, True, True, T6),
    (T1, False, True, T1),
    (T6, False, True, T6),   # kept up to the limit (hysteresis)
    (T6, False, False, T1),  # left beyond it
])
def test_regenerative_raise_with_its_hysteresis(prev, enter, stay, expected):
    inp = ModeInputs(UP, LOAD_POS, P_HI, P_LO, 0.0, age=AGE, regen_enter=enter,
                     regen_stay=stay)
    assert select_mode(prev, inp, TH) == expected


def test_the_paper_table_never_picks_t6():
    for prev in range(1, len(MODE_NAMES) + 1):
        for xd, load in itertools.product((UP, DOWN, 0.0), (LOAD_POS, LOAD_NEG)):
            inp = ModeInputs(xd, load, P_HI, P_LO, 0.0, age=AGE)
            assert select_mode(prev, inp, TH) != T6


def test_a_negative_load_raises_in_t2_even_where_t6_is_allowed():
    inp = ModeInputs(UP, LOAD_NEG, P_HI, P_LO, 0.0, age=AGE, regen_enter=True,
                     regen_stay=True)
    assert select_mode(T6, inp, TH) == T2

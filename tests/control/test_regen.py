"""The regenerative raise T6 (docs/control.md, "Regenerative raise"): the head pressure it
needs, its supply power against T1 and its feasibility, against hand computations from
the force balance and the orifice law written here."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pvtool.control.regen import head_pressures, raise_choice, supply_powers
from pvtool.control.settings import ControllerSettings

S = ControllerSettings()
P0, DP3 = S.regulator.P0, S.regulator.dP_regen  # Pa
RESERVE, BAND = S.modes.regen_reserve, S.modes.regen_band  # Pa


def test_head_pressures_hold_the_load(rig):
    A1, A2 = rig.cylinder.A1, rig.cylinder.A2
    F = 5000.0
    P1_T1, P1_T6 = head_pressures(F, P0, DP3, rig)
    assert P1_T1 * A1 - P0 * A2 == pytest.approx(F)
    assert P1_T6 * A1 - (P1_T6 + DP3) * A2 == pytest.approx(F)


@pytest.mark.parametrize("F", [1000.0, 5000.0])
def test_t6_draws_less_on_either_supply(rig, F):
    """Constant supply: A1 - A2 against A1 at Ps; pump: (F + dP3 A2) + margin (A1 - A2)
    against (F + P0 A2) + margin A1, per m/s of cylinder speed."""
    A1, A2, m = rig.cylinder.A1, rig.cylinder.A2, rig.supply.margin
    P1_T1, P1_T6 = head_pressures(F, P0, DP3, rig)
    W1, W6 = supply_powers(P1_T1, P1_T6, 0.1, 6.9e6, m, 0.0, rig)
    assert (W1, W6) == pytest.approx((6.9e6 * A1 * 0.1, 6.9e6 * (A1 - A2) * 0.1))
    W1, W6 = supply_powers(P1_T1, P1_T6, 0.1, 6.9e6, m, 1.0, rig)
    assert W1 == pytest.approx((F + P0 * A2 + m * A1) * 0.1)
    assert W6 == pytest.approx((F + DP3 * A2 + m * (A1 - A2)) * 0.1)
    assert W6 < W1


def test_feasibility_with_its_band_and_the_meter_in_drop(rig):
    A1, A2 = rig.cylinder.A1, rig.cylinder.A2
    Ps, reserve, band = 6.895e6, RESERVE, BAND

    def F_at(P1_T6):  # the load whose T6 head pressure is P1_T6
        return P1_T6 * (A1 - A2) - DP3 * A2

    def choice(P1_T6, x_vel=0.05):
        c = raise_choice(F_at(P1_T6), x_vel, Ps, 0.0, rig, S)
        return bool(c.enter), bool(c.stay)

    limit = Ps - reserve
    assert choice(limit - band - 1e3) == (True, True)
    assert choice(limit - 0.5 * band) == (False, True)
    assert choice(limit + 1e3) == (False, False)
    # a flow beyond what v2 passes at the reserve's drop: the limit moves down by the
    # drop v2 needs fully open, (Qs / K_full)^2
    K_full = float(np.max(rig.valves[1].K))
    x_vel = 1.5 * K_full * np.sqrt(reserve) / (A1 - A2)
    dP = ((A1 - A2) * x_vel / K_full) ** 2
    assert choice(Ps - dP - band - 1e3, x_vel) == (True, True)
    assert choice(Ps - dP + 1e3, x_vel) == (False, False)
    # the pump's limit is its relief, not the pressure it has now
    c = raise_choice(F_at(rig.supply.P_max - reserve - band - 1e3), 0.05, 1.0e6, 1.0, rig, S)
    assert bool(c.enter)


def test_symbolic_choice_matches_floats(rig):
    s = ca.SX.sym("s", 3)
    c = raise_choice(s[0], s[1], s[2], 0.0, rig, S)
    f = ca.Function("c", [s], [c.enter, c.stay])
    for F in (1000.0, 5200.0, 5500.0, 7000.0):
        ref = raise_choice(F, 0.05, 6.895e6, 0.0, rig, S)
        got = f(np.array([F, 0.05, 6.895e6]))
        assert (float(got[0]), float(got[1])) == (float(ref.enter), float(ref.stay))

"""Tests of pvtool.model.valves: the regularised orifice law, the flow tables, their
inverse and regressors, and the sign conventions of Eqs. (3)-(4)."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from pvtool.model.chambers import chamber_flows
from pvtool.model.params import Rig, Valve
from pvtool.model.valves import (
    flow_gain,
    inverse_flow_gain,
    orifice_flow,
    prepare_valve,
    programmable_valve_flows,
    reg_sqrt,
    table_basis,
    table_gain,
)

DPT = 1.0e4  # Pa

#: A deliberately irregular table: uneven grid, a flat segment, deadband 1.7 V.
ODD = Valve(opening_grid=(0.0, 0.7, 2.0, 3.1, 5.5, 6.0), K=(0.0, 1e-8, 8e-8, 8e-8, 1.2e-7, 4e-7),
            deadband=1.7, v_min=0.0, v_max=10.0)
#: Strictly increasing irregular table (invertible everywhere on the open range).
INC = Valve(opening_grid=(0.0, 0.3, 1.0, 4.0, 8.0), K=(0.0, 2e-9, 5e-8, 3e-7, 6e-7),
            deadband=2.3, v_min=0.0, v_max=10.0)


def _sx_fn(expr_of):
    """CasADi function of one scalar SX input built from a physics function."""
    x = ca.SX.sym("x")
    return ca.Function("f", [x], [expr_of(x)])


# --------------------------------------------------------------------------------------
# reg_sqrt
# --------------------------------------------------------------------------------------


def test_reg_sqrt_is_the_turbulent_law_far_from_zero() -> None:
    dP = np.concatenate([np.geomspace(100 * DPT, 1e8, 200), -np.geomspace(100 * DPT, 1e8, 200)])
    turbulent = np.sign(dP) * np.sqrt(np.abs(dP))
    rel = np.abs(reg_sqrt(dP, DPT) / turbulent - 1.0)
    # (1 + (dPt/dP)^2)^(-1/4) - 1 ~ -(dPt/dP)^2 / 4 <= 2.5e-5 at |dP| = 100 dPt
    assert rel.max() < 2.6e-5
    assert np.all(np.diff(rel[:200]) <= 0), "the error must shrink as |dP| grows"


def test_reg_sqrt_is_linear_near_zero() -> None:
    dP = np.linspace(-1e-3 * DPT, 1e-3 * DPT, 201)
    laminar = dP / np.sqrt(DPT)
    assert np.allclose(reg_sqrt(dP, DPT), laminar, rtol=1e-6, atol=0.0)


def test_reg_sqrt_is_odd_and_increasing() -> None:
    dP = np.concatenate([np.linspace(0, 5 * DPT, 500, endpoint=False),
                         np.geomspace(5 * DPT, 1e8, 500)])
    assert np.array_equal(reg_sqrt(-dP, DPT), -reg_sqrt(dP, DPT))
    assert reg_sqrt(0.0, DPT) == 0.0
    assert np.all(np.diff(reg_sqrt(dP, DPT)) > 0)


def test_reg_sqrt_derivative_at_zero_is_finite_by_ad() -> None:
    dP, dPt = ca.SX.sym("dP"), ca.SX.sym("dPt")
    y = reg_sqrt(dP, dPt)
    grad = ca.Function("g", [dP, dPt], [ca.gradient(y, dP), ca.gradient(y, dPt),
                                       ca.hessian(y, dP)[0]])
    d_dP, d_dPt, h = (float(v) for v in grad(0.0, DPT))
    assert np.isfinite([d_dP, d_dPt, h]).all()
    assert d_dP == pytest.approx(DPT ** -0.5, rel=1e-14)  # laminar slope 1/sqrt(dPt)
    assert d_dPt == 0.0 and h == 0.0  # odd in dP
    # the chain through a closed valve (K = 0 below the deadband) is NaN-free too
    x = ca.SX.sym("x")
    q = orifice_flow(dP, x, INC, DPT)
    J = ca.Function("J", [dP, x], [ca.jacobian(q, ca.vertcat(dP, x))])
    for args in [(0.0, 0.0), (0.0, INC.deadband), (0.0, 5.0), (1e6, 0.0)]:
        assert np.isfinite(np.asarray(J(*args))).all(), args


# --------------------------------------------------------------------------------------
# Flow tables
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("valve", [ODD, INC], ids=["odd", "increasing"])
def test_flow_gain_is_zero_below_the_deadband(valve: Valve) -> None:
    x = np.linspace(-5.0, valve.deadband, 300)
    assert np.all(flow_gain(x, valve) == 0.0)
    assert flow_gain(valve.deadband + 1e-6, valve) > 0.0


@pytest.mark.parametrize("valve", [ODD, INC], ids=["odd", "increasing"])
def test_flow_gain_hits_the_knots_and_is_linear_between(valve: Valve) -> None:
    g, K = np.array(valve.opening_grid), np.array(valve.K)
    assert np.allclose(flow_gain(valve.deadband + g, valve), K, rtol=1e-12, atol=1e-22)
    mid = 0.5 * (g[1:] + g[:-1])
    assert np.allclose(flow_gain(valve.deadband + mid, valve), 0.5 * (K[1:] + K[:-1]),
                       rtol=1e-12, atol=1e-22)
    # flat beyond the last knot
    beyond = valve.deadband + g[-1] + np.array([1e-3, 0.5, 100.0])
    assert np.all(flow_gain(beyond, valve) == pytest.approx(K[-1], rel=1e-14))


def test_flow_gain_of_the_rig_valves_is_monotone(rig: Rig) -> None:
    x = np.linspace(-1.0, 11.0, 5001)
    for v in (*rig.valves, ODD, INC):
        k = flow_gain(x, v)
        assert np.all(np.diff(k) >= 0), v
        assert k[0] == 0.0 and k[-1] == pytest.approx(v.K[-1])
    cv = rig.conventional
    assert np.all(np.diff(flow_gain(x, cv)) >= 0)


def test_inverse_flow_gain_inverts_flow_gain_on_the_open_range() -> None:
    for v in (INC, ODD):
        top = v.deadband + v.opening_grid[-1]
        x = np.linspace(v.deadband + 1e-3, top, 2001)
        K = flow_gain(x, v)
        assert np.allclose(flow_gain(inverse_flow_gain(K, v), v), K, rtol=1e-9, atol=0.0)
    # strictly increasing table: the opening itself comes back
    x = np.linspace(INC.deadband + 1e-3, INC.deadband + INC.opening_grid[-1], 2001)
    assert np.allclose(inverse_flow_gain(flow_gain(x, INC), INC), x, rtol=0.0, atol=1e-9)


def test_inverse_flow_gain_is_closed_for_no_flow_and_saturates() -> None:
    for v in (INC, ODD):
        assert np.all(inverse_flow_gain(np.array([0.0, -1e-9, -1.0]), v) == 0.0)
        top = v.deadband + v.opening_grid[-1]
        assert inverse_flow_gain(2.0 * v.K[-1], v) == pytest.approx(top)
        k_small = 1e-3 * v.K[1]
        assert v.deadband < inverse_flow_gain(k_small, v) < v.deadband + v.opening_grid[1]


def test_prepared_valves_give_the_same_tables_and_inverses(rig: Rig) -> None:
    """The engine's clamp form of a table (prepare_valve, clamp_sum) against the segment
    sum, on the rig's valves and the irregular tables: equal to rounding, zero at and
    below the deadband exactly, non-decreasing to the last bit; the prepared inverse is
    the same segment sum."""
    for v in (*rig.valves, rig.conventional, ODD, INC):
        p = prepare_valve(v)
        x = np.linspace(v.deadband - 1.0, v.deadband + v.opening_grid[-1] + 1.0, 20001)
        K, Kp = flow_gain(x, v), flow_gain(x, p)
        assert np.max(np.abs(Kp - K)) <= 1e-13 * v.K[-1], v
        assert np.all(Kp[x <= v.deadband] == 0.0)
        assert np.all(np.diff(Kp) >= 0.0)
        k = np.linspace(-0.1 * v.K[-1], 1.2 * v.K[-1], 20001)
        s, sp = inverse_flow_gain(k, v), inverse_flow_gain(k, p)
        assert np.array_equal(sp, s)
        # the same in CasADi, the valve prepared from symbolic knots as the engine does
        Ks = ca.SX.sym("K", len(v.K))
        sym = prepare_valve(replace(v, K=tuple(Ks[i] for i in range(len(v.K)))))
        xs, ks = ca.SX.sym("x"), ca.SX.sym("k")
        f = ca.Function("f", [xs, ks, Ks], [flow_gain(xs, sym), inverse_flow_gain(ks, sym)])
        fm = f.map(len(x[::100]))
        Kc, sc = (np.asarray(a).ravel() for a in fm(x[::100], k[::100], np.asarray(v.K)))
        assert np.allclose(Kc, Kp[::100], rtol=1e-14, atol=1e-30)
        assert np.allclose(sc, sp[::100], rtol=1e-14, atol=1e-14)


def test_table_basis_reproduces_table_gain() -> None:
    rng = np.random.default_rng(3)
    grid = ODD.opening_grid
    s = np.concatenate([np.linspace(-1.0, 7.0, 801), np.array(grid)])
    W = np.array(table_basis(s, grid))  # (n-1, len(s))
    assert W.shape == (len(grid) - 1, len(s))
    assert np.all(W >= -1e-15) and np.all(W.sum(axis=0) <= 1 + 1e-12)
    for _ in range(5):
        K = np.concatenate([[0.0], np.cumsum(rng.uniform(0, 1e-7, len(grid) - 1))])
        assert np.allclose(K[1:] @ W, table_gain(s, grid, K), rtol=1e-12, atol=1e-22)
    # the weights are the exact derivative of the gain with respect to the knots
    Ks = ca.SX.sym("K", len(grid))
    ss = ca.SX.sym("s")
    dK = ca.Function("dK", [ss, Ks], [ca.jacobian(table_gain(ss, grid, Ks), Ks)])
    for si in (0.3, 1.5, 2.0, 4.0, 6.5):
        expected = np.array(table_basis(si, grid), dtype=float)
        assert np.allclose(np.asarray(dK(si, np.zeros(len(grid)))).ravel()[1:], expected)


def test_numpy_and_casadi_evaluations_agree() -> None:
    x = np.linspace(-1.0, 11.0, 601)
    dP = np.linspace(-3e6, 7e6, 601)
    cases = {
        "reg_sqrt": (lambda z: reg_sqrt(z, DPT), dP),
        "flow_gain": (lambda z: flow_gain(z, ODD), x),
        "inverse_flow_gain": (lambda z: inverse_flow_gain(z, ODD), np.linspace(-1e-7, 5e-7, 601)),
        "orifice_flow": (lambda z: orifice_flow(2e6 - z * 4e5, z, INC, DPT), x),
    }
    for name, (f, arg) in cases.items():
        num = f(arg)
        fn = _sx_fn(f)
        sym = np.asarray(fn.map(len(arg))(arg[None, :])).ravel()
        assert np.allclose(num, sym, rtol=1e-13, atol=0.0), name


# --------------------------------------------------------------------------------------
# Valve stage orientation, Eq. (4)
# --------------------------------------------------------------------------------------


def test_flow_directions_and_chamber_flows(rig: Rig) -> None:
    Ps, Pt = rig.supply.Ps, rig.supply.Pt
    P1, P2 = 3.0e6, 1.0e6
    x = (6.0, 6.0, 6.0, 6.0, 6.0)
    Qv = programmable_valve_flows(P1, P2, Ps, Pt, x, rig.valves, rig.dPt)
    # each valve flows from high to low pressure, with K(6 V) reg_sqrt(dP)
    drops = (P1 - Pt, Ps - P1, P1 - P2, Ps - P2, P2 - Pt)
    for i, (q, dp) in enumerate(zip(Qv, drops, strict=True)):
        assert q > 0, f"Qv{i + 1}"
        assert q == pytest.approx(flow_gain(6.0, rig.valves[i]) * reg_sqrt(dp, rig.dPt))
    Q1, Q2 = chamber_flows(Qv)
    assert Q1 == pytest.approx(Qv[1] - Qv[0] - Qv[2])  # into the head chamber
    assert Q2 == pytest.approx(-Qv[2] - Qv[3] + Qv[4])  # out of the rod chamber
    # reversed pressure drop (P2 > P1): the cross-port flow reverses sign
    Qv_rev = programmable_valve_flows(P2, P1, Ps, Pt, x, rig.valves, rig.dPt)
    assert Qv_rev[2] == pytest.approx(-Qv[2])

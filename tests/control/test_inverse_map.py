"""Pressure-compensated inverse valve mapping, per mode."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from pvtool.control.inverse_map import (
    ValveLevel,
    open_for_flow,
    programmable_commands,
)
from pvtool.control.modes import R1, R2, R3, T1, T2, T3, T4, T5
from pvtool.control.spool_map import conventional_command
from pvtool.model.chambers import chamber_flows
from pvtool.model.rigfile import load_rig
from pvtool.model.valves import conventional_valve_flows, orifice_flow, programmable_valve_flows

RIG = load_rig(Path(__file__).resolve().parents[2] / "data" / "rig.toml")
Ps, Pt = RIG.supply.Ps, RIG.supply.Pt


def _flows_at_commands(v, P1, P2, rig=RIG):
    """Valve flows the (controller's) maps give at openings equal to the commands."""
    return programmable_valve_flows(P1, P2, Ps, Pt, v, rig.valves, rig.dPt)


def settled(mode, Q1M, Q2M, P1, P2, **kw):
    """Commands with the valves' estimated openings at their commands (settled), as in a
    steady state: the split valve of T2/T3 then sees the cross-port flow at v3's
    command."""
    first = programmable_commands(mode, Q1M, Q2M, P1, P2, RIG, ValveLevel(**kw))
    x = tuple(float(v) for v in first.v)
    return programmable_commands(mode, Q1M, Q2M, P1, P2, RIG, ValveLevel(x_est=x, **kw))


def _check(mode, Q1M, Q2M, P1, P2, used):
    cmd = settled(mode, Q1M, Q2M, P1, P2)
    v = [float(x) for x in cmd.v]
    Qv = _flows_at_commands(v, P1, P2)
    Q1, Q2 = chamber_flows(Qv)
    assert Q1 == pytest.approx(Q1M, rel=1e-6)
    assert Q2 == pytest.approx(Q2M, rel=1e-6)
    for i in range(5):
        if i + 1 not in used:
            assert v[i] == 0.0, f"v{i + 1} should be shut in mode {mode}"
        else:
            assert RIG.valves[i].deadband < v[i] <= RIG.valves[i].v_max
    assert float(cmd.clip) == 0.0
    return v, Qv


def test_T1_and_R2_meter_in_meter_out():
    for mode in (T1, R2):
        v, Qv = _check(mode, 3e-5, 1.6e-5, 1.5e6, 2e5, used=(2, 5))
        assert Qv[1] == pytest.approx(3e-5) and Qv[4] == pytest.approx(1.6e-5)


def test_T2_cross_port_serves_the_rod_side():
    # negative load: P2 above P1, regeneration from the rod to the head side, the
    # off-side head at its set pressure (the state the off-side paths are planned for)
    v, Qv = _check(T2, 3e-5, 1.6e-5, 2e5, 1.5e6, used=(2, 3))
    assert Qv[2] == pytest.approx(-1.6e-5)  # P2 -> P1
    assert Qv[1] == pytest.approx(3e-5 - 1.6e-5)


def test_T3_and_R1_regeneration_and_v5_takes_the_rest():
    for mode in (T3, R1):
        v, Qv = _check(mode, -3e-5, -1.6e-5, 1.5e6, 2e5, used=(3, 5))
        assert Qv[2] == pytest.approx(3e-5)  # Qv3 = -Q1M
        assert Qv[4] == pytest.approx(-1.6e-5 + Qv[2])  # Qv5 = Q2M + Qv3


def test_T4_and_T5_head_to_tank_supply_to_rod():
    for mode in (T4, T5):
        v, Qv = _check(mode, -3e-5, -1.6e-5, 2e5, 3e5, used=(1, 4))
        assert Qv[0] == pytest.approx(3e-5) and Qv[3] == pytest.approx(1.6e-5)


@pytest.mark.parametrize("mode, working, off_index, off_valves", [
    (T1, 1.5e6, 1, (5,)), (T3, 1.5e6, 1, (3, 5)), (R1, 1.5e6, 1, (3, 5)),
    (T2, 1.5e6, 0, (1, 3)), (T5, 1.5e6, 0, (1,))])
def test_offside_paths_are_planned_at_the_set_pressure(mode, working, off_index, off_valves):
    """An off-side valve's command does not follow the measured off-side pressure (it is
    planned at P0), so at a fixed command its flow grows with that pressure: the orifice
    pulls the chamber back to P0 by itself (docs/control.md, "Valve level")."""
    Q1M, Q2M = {T1: (3e-5, 1.6e-5), T3: (-3e-5, -1.6e-5), R1: (-3e-5, -1.6e-5),
                T2: (-1e-5, 1.6e-5), T5: (-3e-5, -1.6e-5)}[mode]
    cmds = []
    for P_off in (1.2e5, 2e5, 4e5):
        P = [working, working]
        P[off_index] = P_off
        cmds.append([float(x) for x in settled(mode, Q1M, Q2M, *P).v])
    for i in off_valves:
        assert cmds[0][i - 1] == pytest.approx(cmds[1][i - 1], abs=1e-9), (mode, i)
        assert cmds[2][i - 1] == pytest.approx(cmds[1][i - 1], abs=1e-9), (mode, i)
    outlet = {T1: 5, T3: 5, R1: 5, T2: 1, T5: 1}[mode]
    P_lo, P_hi = [working, working], [working, working]
    P_lo[off_index], P_hi[off_index] = 1.2e5, 4e5
    v = cmds[1]
    lo = _flows_at_commands(v, *P_lo)[outlet - 1]
    hi = _flows_at_commands(v, *P_hi)[outlet - 1]
    assert v[outlet - 1] > RIG.valves[outlet - 1].deadband, (mode, v)
    assert hi > lo > 0.0


def test_R3_all_closed():
    cmd = programmable_commands(R3, 3e-5, 1e-5, 1.5e6, 2e5, RIG)
    assert [float(x) for x in cmd.v] == [0.0] * 5
    assert float(cmd.clip) == 0.0


def test_negative_request_is_clipped_and_flagged():
    cmd = programmable_commands(T1, -1e-5, 1e-5, 1.5e6, 2e5, RIG)
    assert float(cmd.v[1]) == 0.0
    assert float(cmd.clip) == 1.0


def test_full_opening_clip():
    cmd = programmable_commands(T1, 1.0, 1e-5, 1.5e6, 2e5, RIG)  # 1 m^3/s: impossible
    assert float(cmd.v[1]) == pytest.approx(RIG.valves[1].v_max)
    assert float(cmd.clip) == 1.0


def test_wrong_sign_pressure_drop_keeps_valve_shut():
    # T3 needs P1 > P2 for the cross-port flow
    cmd = programmable_commands(T3, -3e-5, -1.6e-5, 2e5, 1.5e6, RIG)
    assert float(cmd.v[2]) == 0.0
    assert float(cmd.clip) == 1.0


def test_saturated_cross_port_is_made_up_by_v5_in_T3():
    """The v5 request uses the flow the clipped v3 really passes (model)."""
    cmd = settled(T3, -1.0e-3, -1.0e-4, 3e5, 2e5)
    assert float(cmd.v[2]) == pytest.approx(10.0)
    Qv = _flows_at_commands([float(x) for x in cmd.v], 3e5, 2e5)
    assert Qv[4] == pytest.approx(-1.0e-4 + Qv[2], rel=1e-6)


def test_split_valve_waits_for_the_cross_port_valve():
    """v3 just commanded (still shut, at rest): v5 does not drain the flow v3 will pass
    later, only the rod chamber's own outflow; with v3 settled it drains both."""
    shut = programmable_commands(T3, -3e-5, 1.0e-5, 1.5e6, 2e5, RIG, ValveLevel())
    Qv = _flows_at_commands([float(x) for x in shut.v], 1.5e6, 2e5)
    assert Qv[4] == pytest.approx(1.0e-5, rel=1e-6)
    ready = settled(T3, -3e-5, 1.0e-5, 1.5e6, 2e5)
    Qv = _flows_at_commands([float(x) for x in ready.v], 1.5e6, 2e5)
    assert Qv[4] == pytest.approx(1.0e-5 + 3e-5, rel=1e-6)


def test_no_supply_makeup_for_an_offside_inflow_request():
    """T1 with the rod chamber asking for inflow (Q2M < 0), even near vacuum: the
    programmable valve has no path for it in T1 (the rig's check valves fill a chamber
    below tank pressure); the request is flagged, no supply valve opens."""
    for P2 in (2e5, 2e4):
        cmd = programmable_commands(T1, 3e-5, -1e-5, 1.5e6, P2, RIG)
        v = [float(x) for x in cmd.v]
        assert v[3] == 0.0 and v[4] == 0.0 and float(cmd.clip) == 1.0


def _full_flow(valve, dP):
    """Full-open flow (m^3/s) of a cartridge at the drop dP (Pa), from the orifice law
    written out here (not the code under test)."""
    return float(valve.K[-1]) * dP * (dP**2 + RIG.dPt**2) ** -0.25


def test_T3_split_is_continuous_and_sends_the_overflow_to_v1():
    """Below v3's full-open capacity v1 stays shut; beyond it v3 is fully open and v1
    takes exactly the rest, so v1's flow grows from zero as the request passes the
    capacity (no switched state)."""
    P1, P2 = 4e5, 2e5
    cap3 = _full_flow(RIG.valves[2], P1 - P2)
    below = settled(T3, -0.9 * cap3, -0.9 * cap3, P1, P2)
    assert float(below.boost) == 0.0
    assert _flows_at_commands([float(x) for x in below.v], P1, P2)[0] == 0.0
    for r in (1.01, 1.2, 1.5):
        cmd = settled(T3, -r * cap3, -r * cap3, P1, P2)
        v = [float(x) for x in cmd.v]
        assert v[2] == pytest.approx(RIG.valves[2].v_max)
        Qv = _flows_at_commands(v, P1, P2)
        assert Qv[0] == pytest.approx((r - 1.0) * cap3, rel=1e-6)
        assert float(cmd.boost) == 1.0
    assert float(programmable_commands(T1, 1e-5, 0.0, P1, P2, RIG).boost) == 0.0


def test_T3_split_keeps_v5_in_reserve():
    """With the rod chamber needing little inflow, the cross port is given no more than
    that need plus 85 % of v5's full-open flow: the rest of the head outflow goes to
    tank through v1, so v5 is never asked beyond its capacity."""
    P1, P2 = 2.0e6, 2e5
    cap5 = _full_flow(RIG.valves[4], P2)
    need = 1.0e-5
    cmd = settled(T3, -5.0e-4, -need, P1, P2)
    Qv = _flows_at_commands([float(x) for x in cmd.v], P1, P2)
    assert Qv[2] == pytest.approx(need + 0.85 * cap5, rel=1e-6)
    assert Qv[0] == pytest.approx(5.0e-4 - Qv[2], rel=1e-6)
    assert Qv[4] == pytest.approx(0.85 * cap5, rel=1e-6)


def test_ready_valves_sit_below_their_deadband():
    cmd = programmable_commands(T3, 1e-6, 0.0, 1.5e6, 2e5, RIG, ValveLevel(v_ready=0.1))
    v = [float(x) for x in cmd.v]
    db = [vv.deadband for vv in RIG.valves]
    assert v[1] == 0.0 and v[3] == 0.0  # not part of T3
    assert v[2] == pytest.approx(db[2] - 0.1)  # part of T3, no request: ready, still shut
    assert v[0] == pytest.approx(db[0] - 0.1)  # v1 (the overflow's) ready too
    Qv = _flows_at_commands(v, 1.5e6, 2e5)
    assert Qv[2] == 0.0


def test_inverse_through_a_different_model():
    """The controller inverts its own maps: a plant with 15 % larger gains passes 15 %
    more, i.e. the mapping does not read the plant."""
    big = dataclasses.replace(RIG, valves=tuple(
        dataclasses.replace(v, K=tuple(1.15 * k for k in v.K)) for v in RIG.valves))
    cmd = settled(T1, 3e-5, 1.6e-5, 1.5e6, 2e5)
    Qv = _flows_at_commands([float(x) for x in cmd.v], 1.5e6, 2e5, big)
    assert Qv[1] == pytest.approx(1.15 * 3e-5, rel=1e-6)


@pytest.mark.parametrize("dP", [1e5, 1e6, 5e6])
@pytest.mark.parametrize("Q", [1e-6, 5e-5, 2e-4])
def test_open_for_flow_inverts_the_table(dP, Q):
    valve = RIG.valves[1]
    o = open_for_flow(Q, dP, valve, RIG.dPt)
    assert float(orifice_flow(dP, float(o.v), valve, RIG.dPt)) == pytest.approx(
        min(Q, float(o.Q)), rel=1e-6)


@pytest.mark.parametrize("N", [2e-3, -2e-3, 1e-1, -1e-1])
def test_conventional_spool_meets_net_flow_demand(N):
    P1, P2 = 1.5e6, 4e5
    c1, c2 = RIG.cylinder.A1 / 6e-4, RIG.cylinder.A2 / 5e-4
    cmd = conventional_command(N, c1, c2, P1, P2, RIG)
    u = float(cmd.u)
    assert np.sign(u) == np.sign(N)
    Qv = conventional_valve_flows(P1, P2, Ps, Pt, u, RIG.conventional, RIG.dPt)
    Q1, Q2 = chamber_flows(Qv)
    if float(cmd.clip) == 0.0:
        assert c1 * Q1 + c2 * Q2 == pytest.approx(N, rel=1e-6)
    else:  # beyond full opening: spool at the stop
        assert abs(u) == pytest.approx(RIG.conventional.v_max)
    assert Q1 == pytest.approx(float(cmd.Q1), rel=1e-6)


def test_programmable_commands_sx_matches_floats():
    s = ca.SX.sym("s", 5)
    level = ValveLevel(x_est=(0.0, 2.5, 3.0, 0.0, 2.2), xd_est=(0.0, 10.0, -5.0, 0.0, 1.0),
                       horizon=6e-3, dP3_rate=1e6, v_ready=0.1)
    cmd = programmable_commands(s[0], s[1], s[2], s[3], s[4], RIG, level)
    f = ca.Function("f", [s], [ca.vertcat(*cmd.v, cmd.clip)])
    for mode in range(1, 9):
        for args in ((3e-5, 1.6e-5, 1.5e6, 2e5), (-3e-5, -1.6e-5, 1.5e6, 2e4),
                     (3e-5, 1.6e-5, 3e5, 1.5e6)):
            ref = programmable_commands(mode, *args, RIG, level)
            got = np.asarray(f([mode, *args])).ravel()
            want = [float(x) for x in (*ref.v, ref.clip)]
            assert np.allclose(got, want), (mode, args)
            assert np.all(np.isfinite(got))

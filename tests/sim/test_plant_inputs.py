"""The plant's per-period inputs (payload and disturbance torque schedules) in the engine
and the scipy reference: applied at the right period, the static equilibria they lead to
(closed forms written here from docs/EQUATIONS.md, "Plant", not from pvtool), the
angular momentum of a payload picked up while moving, and the engine against the
reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.control.simple import PositionController
from pvtool.control.trajectory import PRESETS
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine
from pvtool.sim.reference import simulate_reference
from pvtool.sim.schedule import PlantSchedule, Schedule

CLOSED = CommandSchedule((0.0,), ((0.0, 0.0, 0.0, 0.0, 0.0),))
Q0 = 0.1  # rad


def _x_L(q, rig: Rig):
    g = rig.geometry
    return np.sqrt(g.a**2 + g.b**2 - 2 * g.a * g.b * np.cos(q + g.phi0)) - g.Lmin


def _x_prime(q: float, rig: Rig, h: float = 1e-6) -> float:
    return float((_x_L(q + h, rig) - _x_L(q - h, rig)) / (2 * h))


def _gravity(q: float, rig: Rig, mL: float) -> float:
    a = rig.arm
    return a.Gc0 * math.cos(q) + mL * a.g * a.le * math.cos(q + a.psi)


def _closed_chambers(rig: Rig, q0: float, P10: float, P20: float):
    """Chamber pressures of closed chambers as functions of q: Eq. (3) with no flow
    integrates to P_i = P_i0 -+ beta ln(V_i / V_i0)."""
    c, beta = rig.cylinder, rig.fluid.beta
    V10, V20 = c.Vh1 + c.A1 * _x_L(q0, rig), c.Vh2 - c.A2 * _x_L(q0, rig)

    def p1(q):
        return P10 - beta * np.log((c.Vh1 + c.A1 * _x_L(q, rig)) / V10)

    def p2(q):
        return P20 - beta * np.log((c.Vh2 - c.A2 * _x_L(q, rig)) / V20)

    return p1, p2


def _equilibrium(rig: Rig, x0: np.ndarray, mL: float, T: float) -> float:
    """Angle at which the closed chambers of ``x0`` hold the boom with payload ``mL`` and
    torque ``T``: x'(q) (P1(q) A1 - P2(q) A2) = Gc(q) + mL g lg(q) - T."""
    c = rig.cylinder
    p1, p2 = _closed_chambers(rig, x0[0], x0[2], x0[3])

    def torque(q):
        return _x_prime(q, rig) * (p1(q) * c.A1 - p2(q) * c.A2) - _gravity(q, rig, mL) + T

    return brentq(torque, x0[0] - 0.05, x0[0] + 0.05)


@pytest.fixture(scope="module")
def closed(rig: Rig) -> Engine:
    """All valves shut; payload and torque come from the run's schedule."""
    return Engine(make_plant("programmable"), OpenLoopController(CLOSED), PlantParams(rig))


def test_payload_step_acts_from_its_period_and_the_boom_settles_where_it_should(
        rig: Rig, closed: Engine) -> None:
    plant, a = closed.plant, rig.arm
    pp = PlantParams(rig)  # no payload at t = 0
    # rod side precharged to 2 MPa: the first swing after the step (twice the static
    # sag) expands the rod chamber by ~1.5 MPa, which from 0.2 MPa would open its check
    # valve and end the closed-chamber premise of the closed form
    x0 = plant.initial_state(Q0, pp, P2=2.0e6)
    sched = PlantSchedule(Schedule((0.0, 0.5), (0.0, 25.0)), Schedule.constant(0.0, "linear"))
    f = closed.run(x0, 10.0, pp, schedule=sched).frame
    assert (f.Qc1 == 0).all() and (f.Qc2 == 0).all(), "the chambers must stay closed"
    assert (f.mL[:500] == 0.0).all() and (f.mL[500:] == 25.0).all()
    # at rest before the step, the new gravity load (and inertia) from period 500 on
    assert np.abs(f.qdd[:500]).max() < 1e-9 and np.abs(f.q[:501] - Q0).max() < 1e-12
    M25 = a.Jc + 25.0 * a.le**2
    assert f.qdd[500] == pytest.approx(-25.0 * a.g * a.le * math.cos(Q0 + a.psi) / M25,
                                       rel=1e-9)
    # the closed chambers hold the heavier boom a little lower, with a higher P1
    q_eq = _equilibrium(rig, x0, 25.0, 0.0)
    p1, _ = _closed_chambers(rig, Q0, x0[2], x0[3])
    assert q_eq < Q0
    late = f.t > 8.0
    assert f.q[late].mean() - Q0 == pytest.approx(q_eq - Q0, rel=0.02)
    rise = float(p1(q_eq)) - x0[2]
    assert rise > 0
    assert f.P1[late].mean() - x0[2] == pytest.approx(rise, rel=0.02)


def test_disturbance_ramp_and_the_static_equilibrium_it_leads_to(rig: Rig,
                                                                  closed: Engine) -> None:
    plant = closed.plant
    pp = PlantParams(rig)
    x0 = plant.initial_state(Q0, pp)
    ramp = Schedule((0.0, 0.5, 1.0), (0.0, 0.0, 300.0), "linear")
    f = closed.run(x0, 10.0, pp, schedule=PlantSchedule(disturbance=ramp)).frame
    assert (f.Qc1 == 0).all() and (f.Qc2 == 0).all(), "the chambers must stay closed"
    assert (f.T_dist[:501] == 0.0).all() and f.T_dist[750] == pytest.approx(150.0)
    assert (f.T_dist[1000:] == 300.0).all()
    q_eq = _equilibrium(rig, x0, 0.0, 300.0)
    assert q_eq > Q0  # the torque pushes the boom up against the trapped oil
    assert f.q[f.t > 8.0].mean() - Q0 == pytest.approx(q_eq - Q0, rel=0.02)


@pytest.mark.parametrize("T", [300.0, 900.0])
def test_constant_torque_initial_state_is_a_static_equilibrium(rig: Rig, T: float) -> None:
    """P1 A1 - P2 A2 = (Gc - T) / x'; beyond the gravity torque (900 N m > Gc0 cos q) the
    rod chamber holds the boom and the head chamber is at the given low pressure."""
    plant = make_plant("programmable")
    pp = PlantParams(rig, T0=T)
    x0 = plant.initial_state(Q0, pp)
    c = rig.cylinder
    PL = x0[2] * c.A1 - x0[3] * c.A2
    assert PL == pytest.approx((_gravity(Q0, rig, 0.0) - T) / _x_prime(Q0, rig), rel=1e-7)
    assert min(x0[2], x0[3]) == 2.0e5
    assert (x0[3] > x0[2]) == (T > _gravity(Q0, rig, 0.0))
    d = plant.derivative(x0, [0.0] * plant.n_u, pp)
    assert abs(d[1]) < 1e-12 and d[2] == 0.0 and d[3] == 0.0


@pytest.fixture(scope="module")
def scheduled_pair(rig: Rig):
    """A closed-loop slow raise with a payload picked up at 1.0 s while moving and a
    disturbance torque building up over 0.8-1.6 s: engine and reference frames."""
    traj = PRESETS["slow"]
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    sched = PlantSchedule(Schedule((0.0, 1.0), (0.0, 25.0)),
                          Schedule((0.0, 0.8, 1.6), (0.0, 0.0, 300.0), "linear"))
    eng = Engine(plant, PositionController(traj), pp)
    x0 = plant.initial_state(traj.q0, pp)
    run = eng.run(x0, 2.5, pp, schedule=sched).frame
    ref = simulate_reference(eng, x0, 2.5, pp, schedule=sched).frame
    return run, ref


def test_engine_matches_reference_with_payload_step_and_disturbance(rig: Rig,
                                                                   scheduled_pair) -> None:
    run, ref = scheduled_pair
    Ps = rig.supply.Ps
    assert np.array_equal(run.mL, ref.mL) and np.array_equal(run.T_dist, ref.T_dist)
    assert run.mL.iloc[999] == 0.0 and run.mL.iloc[1000] == 25.0
    assert np.abs(run.q - ref.q).max() < 1e-4
    assert np.abs(run.P1 - ref.P1).max() / Ps < 0.01
    assert np.abs(run.P2 - ref.P2).max() / Ps < 0.01
    assert np.abs(run.z1 - ref.z1).max() < 1e-4
    # the payload changed the plant: the holding pressure rises (controller unaware)
    assert run.P1.iloc[2400:].mean() > run.P1.iloc[500:900].mean() + 1e5


def test_payload_picked_up_while_moving_keeps_the_angular_momentum(rig: Rig,
                                                                   scheduled_pair) -> None:
    """M(0) qd- = M(25) qd+ at the pick-up (a point mass at le picked up at rest), in the
    engine and in the reference; one period's acceleration is the only other change."""
    a = rig.arm
    ratio = a.Jc / (a.Jc + 25.0 * a.le**2)
    for f in scheduled_pair:
        qd_before, qd_after = f.qd.iloc[999], f.qd.iloc[1000]
        assert qd_before > 0.05  # moving up on the slow raise (0.08 rad/s)
        slack = abs(f.qdd.iloc[999]) * 1e-3 / qd_before
        assert qd_after / qd_before == pytest.approx(ratio, abs=2.0 * ratio * slack + 1e-6)

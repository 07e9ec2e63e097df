"""Physics of pvtool.model.plant, run through the compiled engine: static equilibrium,
closed-chamber compressibility, mass conservation per chamber (Eqs. 3-4), energy
bookkeeping (docs/energy.md, "Energy terms") and the second-order valve step response (Eq. 6)."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.model.params import Rig, ValveDynamics
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.valves import flow_gain, reg_sqrt
from pvtool.sim.engine import Engine, SimConfig

CLOSED = CommandSchedule((0.0,), ((0.0, 0.0, 0.0, 0.0, 0.0),))

#: Conventional-valve counterpart of the gentle sequence (spool command u in V, overlap
#: 0.5 V): raise, close in steps, lower, close in steps.
CONVENTIONAL_STEPS = CommandSchedule(
    (0.0, 0.1, 0.6, 0.7, 0.8, 1.0, 1.3, 1.4, 1.5),
    ((0.0,), (1.6,), (1.2,), (0.9,), (0.0,), (-1.2,), (-0.9,), (-0.7,), (0.0,)))


# --------------------------------------------------------------------------------------
# Independent re-statements of the model (written from docs/EQUATIONS.md, "Plant", not
# from pvtool)
# --------------------------------------------------------------------------------------


def _x_L(q: float | np.ndarray, rig: Rig) -> float | np.ndarray:
    g = rig.geometry
    return np.sqrt(g.a**2 + g.b**2 - 2 * g.a * g.b * np.cos(q + g.phi0)) - g.Lmin


def _x_prime(q: float, rig: Rig, h: float = 1e-6) -> float:
    return float((_x_L(q + h, rig) - _x_L(q - h, rig)) / (2 * h))


def _holding_torque(q: float, rig: Rig, mL: float) -> float:
    a = rig.arm
    return a.Gc0 * math.cos(q) + mL * a.g * a.le * math.cos(q + a.psi)


def _stieltjes(V: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Cumulative int V dP (trapezoid in P, exact for piecewise-linear V(P))."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (V[1:] + V[:-1]) * np.diff(P))])


def _mass_balance(f: pd.DataFrame, rig: Rig) -> dict[str, float]:
    """Relative residuals of the per-chamber volume balances, Eq. (3) integrated.

    Head:  int Q1 dt = A1 (x_L - x_L0) + int V1/beta dP1
    Rod:   int Q2 dt = A2 (x_L - x_L0) - int V2/beta dP2
    Residuals at every logged time, divided by the largest |int Q dt| of the run.
    """
    c, beta = rig.cylinder, rig.fluid.beta
    dx = (f.x_L - f.x_L.iloc[0]).to_numpy()
    comp1 = _stieltjes(f.V1.to_numpy(), f.P1.to_numpy()) / beta
    comp2 = _stieltjes(f.V2.to_numpy(), f.P2.to_numpy()) / beta
    vin1, vin2 = f.Vin1.to_numpy(), f.Vin2.to_numpy()
    # the integral of the net valve flows of Eq. (4), from the logged valve flows
    net1 = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(f.t) * (
        (f.Qv2 - f.Qv1 - f.Qv3).to_numpy()[1:] + (f.Qv2 - f.Qv1 - f.Qv3).to_numpy()[:-1]))])
    net2 = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(f.t) * (
        (-f.Qv3 - f.Qv4 + f.Qv5).to_numpy()[1:] + (-f.Qv3 - f.Qv4 + f.Qv5).to_numpy()[:-1]))])
    s1, s2 = np.abs(vin1).max(), np.abs(vin2).max()
    return {
        "head": float(np.abs(vin1 - c.A1 * dx - comp1).max() / s1),
        "rod": float(np.abs(vin2 - c.A2 * dx + comp2).max() / s2),
        "head_end": float(abs(vin1[-1] - c.A1 * dx[-1] - comp1[-1]) / abs(vin1[-1])),
        "rod_end": float(abs(vin2[-1] - c.A2 * dx[-1] + comp2[-1]) / abs(vin2[-1])),
        "head_eq4": float(np.abs(vin1 - net1).max() / s1),
        "rod_eq4": float(np.abs(vin2 - net2).max() / s2),
        "swept_share": float(min(np.abs(c.A1 * dx).max() / s1, np.abs(c.A2 * dx).max() / s2)),
    }


def _energy_balance(f: pd.DataFrame, rig: Rig) -> dict[str, float]:
    """E_supply - (W_mech + E_thr + dE_comp), and against the exact compression work
    int (P1 V1 dP1 + P2 V2 dP2) / beta, both relative to E_supply at the end."""
    beta = rig.fluid.beta
    e = f.iloc[-1]
    stored = e.E_comp - f.E_comp.iloc[0]
    work = (_stieltjes((f.P1 * f.V1).to_numpy(), f.P1.to_numpy())[-1]
            + _stieltjes((f.P2 * f.V2).to_numpy(), f.P2.to_numpy())[-1]) / beta
    return {
        "stored": float((e.E_supply - e.W_mech - e.E_thr - stored) / e.E_supply),
        "exact": float((e.E_supply - e.W_mech - e.E_thr - work) / e.E_supply),
        "E_supply": float(e.E_supply),
    }


# --------------------------------------------------------------------------------------
# Static equilibrium
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("mL", [0.0, 25.0])
@pytest.mark.parametrize("q0", [-0.5, -0.2, 0.0, 0.3, 0.55])
def test_initial_state_holds_the_boom(rig: Rig, mL: float, q0: float) -> None:
    plant = make_plant("programmable")
    c = rig.cylinder
    for P2 in (2e5, 1e6):
        x0 = plant.initial_state(q0, PlantParams(rig, mL=mL), P2=P2)
        assert x0[0] == q0 and x0[1] == 0.0 and x0[3] == P2
        assert np.all(np.delete(x0[4:], plant.i_Pp - 4) == 0.0), \
            "valves closed, at rest, quadratures zero"
        assert x0[plant.i_Pp] == rig.supply.Ps, "the constant supply at Ps"
        PL = x0[2] * c.A1 - x0[3] * c.A2
        assert PL == pytest.approx(_holding_torque(q0, rig, mL) / _x_prime(q0, rig), rel=1e-8)
        # and the plant agrees: no acceleration, no pressure change
        d = plant.derivative(x0, [0.0] * plant.n_u, PlantParams(rig, mL=mL))
        assert abs(d[1]) < 1e-12 and d[2] == 0.0 and d[3] == 0.0


def test_plant_jacobian_is_finite_at_rest(rig: Rig) -> None:
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    x, u = ca.SX.sym("x", plant.n_x), ca.SX.sym("u", plant.n_u)
    dx = ca.vertcat(*plant.derivative(x, u, pp))
    J = ca.Function("J", [x, u], [ca.jacobian(dx, ca.vertcat(x, u))])
    x0 = plant.initial_state(0.0, pp)
    for xs in (x0, np.where(np.arange(plant.n_x) == 3, x0[2], x0)):  # also P1 == P2
        assert np.isfinite(np.asarray(J(xs, np.zeros(plant.n_u)))).all()


@pytest.fixture(scope="module")
def closed_engine(rig: Rig) -> Engine:
    """All valves shut; rig and payload are run inputs, so one engine serves all."""
    return Engine(make_plant("programmable"), OpenLoopController(CLOSED), PlantParams(rig))


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_boom_stays_put_with_closed_valves(rig: Rig, closed_engine: Engine, mL: float) -> None:
    plant = closed_engine.plant
    pp = PlantParams(rig, mL=mL)
    q0 = 0.1
    x0 = plant.initial_state(q0, pp)
    f = closed_engine.run(x0, 2.0, pp).frame
    assert np.abs(f.q - q0).max() < 1e-9, f"boom drifted by {np.abs(f.q - q0).max():.3g} rad"
    assert np.abs(f.P1 - x0[2]).max() < 1e-3 and np.abs(f.P2 - x0[3]).max() < 1e-3
    assert f.E_supply.abs().max() == 0.0 and f.Vin1.abs().max() == 0.0


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_precharge_error_settles_within_compressibility(rig: Rig, closed_engine: Engine,
                                                       mL: float) -> None:
    """P1 2% above the holding pressure: the closed chambers act as springs.

    With no valve flow Eq. (3) integrates to P_i = P_i0 - beta ln(V_i / V_i0) (head) and
    P2 = P20 - beta ln(V2 / V20) (rod); the boom oscillates about the angle where that
    pressure pair holds it, the oscillation decaying as exp(-Df t / (2 M)).
    """
    plant = closed_engine.plant
    pp = PlantParams(rig, mL=mL)
    c, a, beta = rig.cylinder, rig.arm, rig.fluid.beta
    q0 = 0.1
    x0 = plant.initial_state(q0, pp)
    x0[2] *= 1.02
    f = closed_engine.run(x0, 10.0, pp).frame
    q, t = f.q.to_numpy(), f.t.to_numpy()
    V10, V20 = c.Vh1 + c.A1 * _x_L(q0, rig), c.Vh2 - c.A2 * _x_L(q0, rig)

    def p1(qq):
        return x0[2] - beta * np.log((c.Vh1 + c.A1 * _x_L(qq, rig)) / V10)

    def p2(qq):
        return x0[3] - beta * np.log((c.Vh2 - c.A2 * _x_L(qq, rig)) / V20)

    assert np.abs(f.P1 - p1(q)).max() < 1.0, "head chamber is not a closed spring"
    assert np.abs(f.P2 - p2(q)).max() < 1.0, "rod chamber is not a closed spring"

    def torque(qq):
        return _x_prime(qq, rig) * (p1(qq) * c.A1 - p2(qq) * c.A2) - _holding_torque(qq, rig, mL)

    q_eq = brentq(torque, q0 - 0.01, q0 + 0.01)
    shift = q_eq - q0
    assert 0 < shift < 1e-3  # a small rise: the stiffness is beta (A1^2/V1 + A2^2/V2) x'^2
    late = q[t > 8.0].mean() - q0
    assert late == pytest.approx(shift, rel=0.02), "oscillation not centred on equilibrium"
    assert np.abs(q - q0).max() < 2.05 * shift, "swing larger than the spring allows"
    M = a.Jc + mL * a.le**2
    amp0 = np.abs(q[t < 1.0] - q_eq).max()
    amp5 = np.abs(q[(t > 5.0) & (t < 6.0)] - q_eq).max()
    assert amp5 / amp0 == pytest.approx(math.exp(-a.Df / (2 * M) * 5.0), rel=0.05)


# --------------------------------------------------------------------------------------
# Mass and energy over open-loop runs
# --------------------------------------------------------------------------------------


def test_logged_valve_flows_follow_the_orifice_law(gentle_run) -> None:
    f, rig = gentle_run.frame, gentle_run.pp.rig
    Ps, Pt = rig.supply.Ps, rig.supply.Pt
    drops = {1: f.P1 - Pt, 2: Ps - f.P1, 3: f.P1 - f.P2, 4: Ps - f.P2, 5: f.P2 - Pt}
    for i, dp in drops.items():
        expected = flow_gain(f[f"x{i}"].to_numpy(), rig.valves[i - 1]) * reg_sqrt(
            dp.to_numpy(), rig.dPt)
        assert np.allclose(f[f"Qv{i}"], expected, rtol=1e-12, atol=1e-18), f"Qv{i}"
        assert f[f"Qv{i}"].abs().max() > 1e-5, f"valve v{i} never opened in the test run"


def test_mass_is_conserved_in_each_chamber(gentle_run) -> None:
    f, rig = gentle_run.frame, gentle_run.pp.rig
    r = _mass_balance(f, rig)
    assert r["swept_share"] > 0.5, "the run must sweep a real volume"
    assert r["head"] < 5e-3 and r["head_end"] < 5e-3, f"head chamber balance off: {r}"
    assert r["rod"] < 5e-3 and r["rod_end"] < 5e-3, f"rod chamber balance off: {r}"
    assert r["head_eq4"] < 1e-3 and r["rod_eq4"] < 1e-3, f"Vin != int of Eq. (4): {r}"
    assert f.P1.min() > 0 and f.P2.min() > 0


def test_energy_bookkeeping_closes(gentle_run) -> None:
    f, rig = gentle_run.frame, gentle_run.pp.rig
    assert rig.supply.Pt == 0.0  # with Pt != 0 the balance gains a Pt (Q1 - Q2) term
    e = _energy_balance(f, rig)
    assert e["E_supply"] > 100.0
    assert abs(e["stored"]) < 0.01, f"E_supply != W_mech + E_thr + dE_comp: {e}"
    assert abs(e["exact"]) < 1e-4, f"E_supply != W_mech + E_thr + int P V/beta dP: {e}"
    assert f.P_thr.min() >= -1e-9, "throttling must dissipate"
    assert np.allclose(f.P_supply, (rig.supply.Ps - rig.supply.Pt) * (f.Qv2 + f.Qv4), rtol=1e-12)


# --------------------------------------------------------------------------------------
# Conventional valve
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def conventional_frame(rig: Rig) -> pd.DataFrame:
    plant = make_plant("conventional")
    pp = PlantParams(rig)
    eng = Engine(plant, OpenLoopController(CONVENTIONAL_STEPS, "conventional"), pp)
    return eng.run(plant.initial_state(-0.2, pp), 2.0, pp).frame


def test_conventional_plant_conserves_mass(conventional_frame: pd.DataFrame, rig: Rig) -> None:
    f = conventional_frame
    assert (f.Qv3 == 0.0).all(), "the four-way valve has no cross-port path"
    r = _mass_balance(f, rig)
    assert r["swept_share"] > 0.5
    assert r["head"] < 5e-3 and r["head_end"] < 5e-3, f"head chamber balance off: {r}"
    assert r["rod"] < 5e-3 and r["rod_end"] < 5e-3, f"rod chamber balance off: {r}"
    assert r["head_eq4"] < 1e-3 and r["rod_eq4"] < 1e-3, f"Vin != int of Eq. (4): {r}"
    e = _energy_balance(f, rig)
    assert abs(e["stored"]) < 0.01, f"energy bookkeeping off: {e}"


def test_conventional_orifices_are_linked(conventional_frame: pd.DataFrame, rig: Rig) -> None:
    f = conventional_frame
    # one spool: P->A with B->T when extending, A->T with P->B when retracting
    assert np.array_equal(f.x2, f.x5) and np.array_equal(f.x1, f.x4)
    assert ((f.x2 == 0) | (f.x1 == 0)).all()
    assert np.allclose(f.x2 - f.x1, f["xs"], rtol=0, atol=1e-15)
    up = f["xs"] > 0.6
    assert (f.Qv2[up] > 0).all() and (f.Qv5[up] > 0).all() and (f.Qv1[up] == 0).all()
    down = f["xs"] < -0.6
    assert (f.Qv1[down] > 0).all() and (f.Qv4[down] > 0).all() and (f.Qv2[down] == 0).all()
    Ps = rig.supply.Ps
    k = flow_gain(f["xs"].abs().to_numpy(), rig.conventional)
    assert np.allclose(f.Qv2, np.where(f["xs"] > 0, k, 0.0) * reg_sqrt(Ps - f.P1, rig.dPt),
                       rtol=1e-12, atol=1e-18)


# --------------------------------------------------------------------------------------
# Valve step response, wv^2 / (s^2 + 2 zv wv s + wv^2)
# --------------------------------------------------------------------------------------


def _second_order_step(wv: float, zv: float, band: float = 0.02):
    """Unit step response y(t), overshoot and 2% settling time, from the closed forms."""
    if zv < 1.0:
        wd = wv * math.sqrt(1 - zv**2)
        phi = math.acos(zv)

        def y(t):
            return 1 - np.exp(-zv * wv * t) / math.sqrt(1 - zv**2) * np.sin(wd * t + phi)

        overshoot = math.exp(-math.pi * zv / math.sqrt(1 - zv**2))
        # extrema at k pi / wd with |y - 1| = exp(-zv wv t); the last one outside the band
        k = math.floor(math.log(1 / band) * wd / (zv * wv * math.pi))
        t_k, t_zero = k * math.pi / wd, ((k + 1) * math.pi - phi) / wd
        settle = brentq(lambda t: abs(y(t) - 1) - band, t_k, t_zero)
    else:
        r = math.sqrt(zv**2 - 1)
        s1, s2 = -wv * (zv - r), -wv * (zv + r)

        def y(t):
            return 1 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)

        overshoot = 0.0
        settle = brentq(lambda t: 1 - y(t) - band, 0.0, 100.0 / wv)
    return y, overshoot, settle


def _measured(t: np.ndarray, y: np.ndarray, band: float = 0.02) -> tuple[float, float]:
    """Overshoot and the (interpolated) time of the last exit from the +-band."""
    dev = np.abs(y - 1) - band
    k = int(np.nonzero(dev > 0)[0].max())
    settle = t[k] + (t[k + 1] - t[k]) * dev[k] / (dev[k] - dev[k + 1])
    return max(float(y.max()) - 1.0, 0.0), float(settle)


STEP = 5.0  # V, on the cross-port valve v3, from a closed valve at rest


@pytest.fixture(scope="module")
def step_engine(rig: Rig) -> Engine:
    """A step of v3 at t = 0, logged every 0.1 ms (dt is a run input: no new code)."""
    ctrl = OpenLoopController(CommandSchedule((0.0,), ((0.0, 0.0, STEP, 0.0, 0.0),)))
    return Engine(make_plant("programmable"), ctrl, PlantParams(rig), SimConfig(dt=1e-4))


@pytest.mark.parametrize("dyn", [None, (353.6, 0.5), (200.0, 0.7)],
                         ids=["rig", "zv=0.5", "wv=200,zv=0.7"])
def test_valve_step_response_matches_second_order(rig: Rig, step_engine: Engine, dyn) -> None:
    if dyn is not None:
        rig = dataclasses.replace(rig, valve_dynamics=ValveDynamics(wv=dyn[0], zv=dyn[1]))
    wv, zv = rig.valve_dynamics.wv, rig.valve_dynamics.zv
    step = STEP
    pp = PlantParams(rig)
    f = step_engine.run(step_engine.plant.initial_state(0.0, pp), 0.1, pp).frame
    t, y = f.t.to_numpy(), f.x3.to_numpy() / step
    y_exact, os_exact, ts_exact = _second_order_step(wv, zv)
    os_meas, ts_meas = _measured(t, y)
    assert np.abs(y - y_exact(t)).max() < 1e-6, "opening is not the second-order response"
    assert os_meas == pytest.approx(os_exact, abs=1e-3), (os_meas, os_exact)
    assert ts_meas == pytest.approx(ts_exact, rel=0.01), (ts_meas, ts_exact)
    if zv >= 1:
        assert y.max() <= 1.0 + 1e-12, "an overdamped valve must not overshoot"
    # the other, uncommanded valves stay shut
    assert (f[["x1", "x2", "x4", "x5"]] == 0.0).all().all()

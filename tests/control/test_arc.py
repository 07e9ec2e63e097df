"""ARC motion controller: the Step 1/2 identities, and the paper's simulation claims
(gains 35, nominal rig as model and plant) in closed loop through the compiled engine."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from pvtool.control.arc import (
    Desired,
    LoadModel,
    Measured,
    calculable_acceleration,
    desired_load_force_gradient,
    desired_load_force_theta_gradient,
    pressure_terms,
    step1,
    step2,
)
from pvtool.control.estimates import estimate_bounds, holding_payload, initial_estimates
from pvtool.control.modes import MODE_NAMES, R3
from pvtool.control.registry import build_controller
from pvtool.control.regulator import RegulatorGains, RegulatorInput, offside_p2
from pvtool.control.settings import ArcGains, ControllerSettings, RegulatorSettings
from pvtool.control.trajectory import PRESETS, evaluate, moving_intervals
from pvtool.control.valve_observer import observer_step
from pvtool.control.variants import LOG_NAMES, ProgrammableArcController
from pvtool.errors import InputError
from pvtool.model.arm import boom_acceleration
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.metrics import ENERGY_FREE, run_metrics
from pvtool.sim.schedule import PlantSchedule, Schedule

RIG = load_rig(Path(__file__).resolve().parents[2] / "data" / "rig.toml")
G = ArcGains()
R = RegulatorSettings()
REQUIRED_LOGS = ("q_d", "qd_d", "z1", "z2", "z3", "P_Ld", "P_Lda", "mode", "Q1M", "Q2M",
                 "Q_off", "th1", "th2", "th3", "th4", "th5", "th6", "thp1", "thp2", "clip")


def _num(x):
    return float(ca.evalf(ca.SX(x))) if isinstance(x, ca.SX) else float(x)


def _true_theta(mL):
    M = RIG.arm.Jc + mL * RIG.arm.le**2
    return [RIG.arm.Jc / M, RIG.arm.Df / M, 0.0, RIG.fluid.beta, 0.0, 0.0]


# A state off the desired trajectory (rad, rad/s) and desired samples.
STATE = dict(q=0.05, qd=0.31, q_d=0.052, qd_d=0.3, qdd_d=1.5, qddd_d=20.0)
#: Mode ids of the energy-free modes.
ENERGY_FREE_IDS = {MODE_NAMES.index(n) + 1 for n in ENERGY_FREE}


def _md(q, qd, q_d, qd_d, qdd_d, qddd_d=0.0, P1=0.0, P2=0.0):
    """Measurements and desired motion of a period (pressures unused by Step 1)."""
    return Measured(q, qd, P1, P2), Desired(q_d, qd_d, qdd_d, qddd_d)


S_MD = _md(*(STATE[k] for k in ("q", "qd", "q_d", "qd_d", "qdd_d", "qddd_d")))


# ------------------------------------------------------------------- Step 1 and 2


def test_pld_gradient_by_ad_matches_finite_differences():
    th = _true_theta(10.0)
    args = [STATE[k] for k in ("q", "qd", "q_d", "qd_d", "qdd_d")]
    grad = [_num(g) for g in desired_load_force_gradient(*_md(*args), th, RIG, G)]
    h = 1e-6
    for i in range(5):
        a, b = list(args), list(args)
        a[i] += h
        b[i] -= h
        fd = (step1(*_md(*a), th, RIG, G).P_Ld - step1(*_md(*b), th, RIG, G).P_Ld) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-3)


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_step1_closes_the_velocity_loop(mL):
    """With true parameters and PL = P_Ld: z2' = -k2 (th1/th1_min) z2 (Eqs. (15) and (16))."""
    th = _true_theta(mL)
    s = STATE
    s1 = step1(*S_MD, th, RIG, G)
    xp = lever_arm(s["q"], RIG.geometry)
    qdd = boom_acceleration(s["q"], s["qd"], s1.P_Ld, xp, RIG.arm, mL)
    assert qdd - s1.qdd_r == pytest.approx(-G.k2 * th[0] / G.th1_bounds[0] * s1.z2,
                                           rel=1e-9)
    # and P_Lda alone gives the reference acceleration
    qdd_a = boom_acceleration(s["q"], s["qd"], s1.P_Lda, xp, RIG.arm, mL)
    assert qdd_a == pytest.approx(s1.qdd_r, rel=1e-9)


@pytest.mark.parametrize("mL", [0.0, 25.0])
@pytest.mark.parametrize("P2", [2.0e5, 6.0e5])
def test_step2_closes_the_load_force_loop(mL, P2):
    """Working side P1, true parameters, Q1M from Eq. (22) and Q2M from the regulator:
    z3' = -k3 (th4/th4_min) z3 - w3 (th1/Jc) x' z2, with dP_Ld/dt by finite differences
    along the true motion (checks Eqs. (19)-(22) and the AD chain rule through t)."""
    th = _true_theta(mL)
    s = STATE
    q, qd, P1 = s["q"], s["qd"], 2.5e6
    A1, A2, beta = RIG.cylinder.A1, RIG.cylinder.A2, RIG.fluid.beta
    xp = lever_arm(q, RIG.geometry)
    V1, V2 = chamber_volumes(cylinder_position(q, RIG.geometry), RIG.cylinder)
    beta_min = G.beta_bounds[0] * beta
    reg = offside_p2(RegulatorInput(P2, V2, A2, qd, xp, [beta, 0.0]),
                     RegulatorGains(R.kp, beta_min, R.P0))
    s1 = step1(*S_MD, th, RIG, G)
    grad = desired_load_force_gradient(*S_MD, th, RIG, G)
    PL = P1 * A1 - P2 * A2
    terms = pressure_terms(V1, V2, RIG)
    s2 = step2(s1, grad, *S_MD, LoadModel(PL, terms), th, RIG, G)
    Q1M = (_num(s2.N) - terms.c2 * reg.Q) / terms.c1
    # plant: chamber equations, Eq. (3), with the commanded flows
    dP1 = beta / V1 * (Q1M - A1 * xp * qd)
    dP2 = beta / V2 * (A2 * xp * qd - reg.Q)
    dPL = A1 * dP1 - A2 * dP2
    qdd = boom_acceleration(q, qd, PL, xp, RIG.arm, mL)
    assert _num(s2.qdd_hat) == pytest.approx(qdd, rel=1e-9)
    h = 1e-6

    def pld(k):
        return step1(*_md(q + k * h * qd, qd + k * h * qdd, s["q_d"] + k * h * s["qd_d"],
                          s["qd_d"] + k * h * s["qdd_d"], s["qdd_d"] + k * h * s["qddd_d"]),
                     th, RIG, G).P_Ld

    dPLd = (pld(1) - pld(-1)) / (2 * h)
    assert _num(s2.PLd_dot) == pytest.approx(dPLd, rel=1e-5)
    z3 = PL - s1.P_Ld
    expected = -G.k3 * beta / beta_min * z3 - G.w3 * th[0] / RIG.arm.Jc * xp * s1.z2
    assert dPL - dPLd == pytest.approx(expected, rel=1e-5, abs=1.0)


def test_constp0_equals_offside_when_the_offside_is_at_P0():
    """With P2 = P0 (and exact estimates) the off-side chamber's terms cancel: both
    designs ask for the same head flow; away from P0 they differ."""
    th = _true_theta(0.0)
    s = STATE
    q, qd = s["q"], s["qd"]
    A1, A2, beta = RIG.cylinder.A1, RIG.cylinder.A2, RIG.fluid.beta
    xp = lever_arm(q, RIG.geometry)
    V1, V2 = chamber_volumes(cylinder_position(q, RIG.geometry), RIG.cylinder)
    s1 = step1(*S_MD, th, RIG, G)
    grad = desired_load_force_gradient(*S_MD, th, RIG, G)

    def q1m(P2, const):
        reg = offside_p2(RegulatorInput(P2, V2, A2, qd, xp, [beta, 0.0]),
                         RegulatorGains(R.kp, G.beta_bounds[0] * beta, R.P0))
        PL = 2.5e6 * A1 - (R.P0 if const else P2) * A2
        t = pressure_terms(V1, V2, RIG, head=True, rod=not const)
        s2 = step2(s1, grad, *S_MD, LoadModel(PL, t), th, RIG, G)
        return (_num(s2.N) - t.c2 * reg.Q) / t.c1

    assert q1m(R.P0, True) == pytest.approx(q1m(R.P0, False), rel=1e-9)
    assert abs(q1m(6e5, True) - q1m(6e5, False)) > 1e-6


def test_constp0_pressure_terms_drop_the_offside_chamber():
    t = pressure_terms(5e-4, 6e-4, RIG, head=True, rod=False)
    assert t.c2 == 0.0 and t.a == pytest.approx(RIG.cylinder.A1**2 / 5e-4)
    t = pressure_terms(5e-4, 6e-4, RIG, head=False, rod=True)
    assert t.c1 == 0.0 and t.a == pytest.approx(RIG.cylinder.A2**2 / 6e-4)


def test_calculable_acceleration_is_the_model():
    th = _true_theta(25.0)
    xp = lever_arm(0.1, RIG.geometry)
    assert calculable_acceleration(0.1, 0.2, 5000.0, th, RIG, G) == pytest.approx(
        boom_acceleration(0.1, 0.2, 5000.0, xp, RIG.arm, 25.0), rel=1e-12)


def test_payload_estimate_from_holding_pressures():
    pp = PlantParams(RIG, mL=25.0)
    x0 = make_plant("programmable").initial_state(0.1, pp)
    assert holding_payload(x0[:4], RIG) == pytest.approx(25.0, rel=1e-9)
    th, thp = initial_estimates(RIG, dataclasses.replace(G, load_init=True), x0[:4])
    assert th[0] == pytest.approx(_true_theta(25.0)[0], rel=1e-9)
    # th2 = Df/M of the same payload (v0.1 started it at Df/Jc whatever th1 was)
    assert th[1] == pytest.approx(_true_theta(25.0)[1], rel=1e-9)
    assert thp == [RIG.fluid.beta, 0.0]
    th_off, _ = initial_estimates(RIG, G, x0[:4])  # the default: adaptation alone
    assert not G.load_init and th_off[0] == 1.0
    assert th_off[1] == pytest.approx(RIG.arm.Df / RIG.arm.Jc)
    lo, hi, plo, phi = estimate_bounds(RIG, G)
    assert all(a <= v <= b for v, a, b in zip(th, lo, hi, strict=True))


# --------------------------------------------------------------------- controllers


def test_build_arc_controller_names_and_logs():
    for name in ("offside", "constp0", "conventional"):
        c = build_controller(name, RIG, PRESETS["slow"])
        assert c.name == name
        assert set(REQUIRED_LOGS) <= set(c.log_names)
        assert c.exo_names == ("q_d", "qd_d", "qdd_d", "qddd_d")
        assert c.plant_kind == ("conventional" if name == "conventional" else "programmable")
    assert LOG_NAMES[:len(REQUIRED_LOGS)] == REQUIRED_LOGS
    with pytest.raises(InputError):
        build_controller("bogus", RIG, PRESETS["slow"])


def test_exogenous_is_the_trajectory():
    c = build_controller("offside", RIG, PRESETS["fast"])
    t = np.linspace(0.0, 6.0, 601)
    w = c.exogenous(t)
    s = evaluate(PRESETS["fast"], t)
    assert np.array_equal(w, np.vstack([s.q_d, s.qd_d, s.qdd_d, s.qddd_d]))


def test_new_gains_do_not_change_the_generated_code():
    traj = PRESETS["slow"]
    pp = PlantParams(RIG)
    plant = make_plant("programmable")
    a = Engine(plant, build_controller("offside", RIG, traj), pp, SimConfig())
    other = ControllerSettings(arc=dataclasses.replace(G, k1=20.0, gamma=(1.0,) * 6),
                               regulator=dataclasses.replace(R, kp=20.0))
    b = Engine(plant, ProgrammableArcController(RIG, traj, other), pp, SimConfig())
    assert a.structure_key() == b.structure_key()
    c = Engine(plant, build_controller("constp0", RIG, traj), pp, SimConfig())
    assert c.structure_key() != a.structure_key()


# ------------------------------------------------------ closed loop: paper's claims

_RUNS: dict = {}


def _run(name, traj, mL, plant_rig=None):
    key = (name, traj, mL, None if plant_rig is None else id(plant_rig))
    if key not in _RUNS:
        spec = PRESETS[traj]
        ctrl = build_controller(name, RIG, spec)
        plant = make_plant(ctrl.plant_kind)
        pp = PlantParams(plant_rig or RIG, mL=mL)
        engine = Engine(plant, ctrl, pp, SimConfig())
        x0 = plant.initial_state(spec.q0, pp)
        _RUNS[key] = engine.run(x0, spec.t_end, pp).frame
    return _RUNS[key]


SCENARIOS = [(t, m) for t in ("slow", "fast") for m in (0.0, 25.0)]


@pytest.mark.parametrize("traj,mL", SCENARIOS)
def test_offside_tracking_accuracy(traj, mL):
    """Paper: max error below 0.01 rad, final error at resolution level (< 1 mrad)."""
    f = _run("offside", traj, mL)
    z1 = f["z1"].to_numpy()
    assert np.max(np.abs(z1)) < 0.01
    assert abs(z1[-1]) < 1e-3
    assert set(np.unique(f["mode"])) <= set(range(1, len(MODE_NAMES) + 1))
    lo, hi, plo, phi = estimate_bounds(RIG, G)
    for i in range(6):
        est = f[f"th{i + 1}"].to_numpy()
        assert np.all(est >= lo[i] - 1e-9 * abs(lo[i])) and np.all(est <= hi[i] * (1 + 1e-9)
                                                                  + 1e-12)


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_offside_lowers_for_free_on_the_slow_move(mL):
    """Paper: zero supply energy while lowering (T3, R1, R3; 5-9 s on the slow move)."""
    f = _run("offside", "slow", mL)
    start, end = moving_intervals(PRESETS["slow"])[1]
    low = f[(f.t >= start) & (f.t <= end)]
    assert set(np.unique(low["mode"])) <= ENERGY_FREE_IDS
    assert low["E_supply"].iloc[-1] - low["E_supply"].iloc[0] == pytest.approx(0.0, abs=1e-6)
    assert low["Qs"].abs().max() == 0.0
    # while raising the same controller does draw from the supply
    assert f["E_supply"].iloc[-1] > 100.0


def _offside_deviation(f):
    """|P_off - P0| over the tracking modes T1-T5 (the off-side is P1 in T2/T5, else P2)."""
    mode = f["mode"].to_numpy()
    tracking = np.isin(mode, [1, 2, 3, 4, 5])
    P_off = np.where(np.isin(mode, [2, 5]), f["P1"].to_numpy(), f["P2"].to_numpy())
    return np.abs(P_off[tracking] - R.P0)


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_offside_pressure_stays_near_P0_slow(mL):
    """Paper: off-side pressure almost constant at P0; here RMS < 20 kPa on the slow move
    (measured 1.3 and 3.6 kPa)."""
    dev = _offside_deviation(_run("offside", "slow", mL))
    assert np.sqrt(np.mean(dev**2)) < 20e3


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_offside_pressure_stays_near_P0_fast(mL):
    """While tracking on the fast move, RMS < 50 kPa off P0 (v0.1: RMS
    125-160 kPa; now with the valve lag compensated: measured 14 and 20 kPa)."""
    dev = _offside_deviation(_run("offside", "fast", mL))
    assert np.sqrt(np.mean(dev**2)) < 50e3


@pytest.mark.parametrize("mL", [0.0, 25.0])
def test_offside_pressure_peak_fast(mL):
    """While tracking on the fast move, max < 200 kPa off P0 (v0.1: peaks
    0.3-0.7 MPa; measured 64 and 73 kPa)."""
    dev = _offside_deviation(_run("offside", "fast", mL))
    assert dev.max() < 200e3


@pytest.mark.parametrize("traj,mL", [("slow", 25.0), ("fast", 25.0)])
def test_payload_estimate_converges(traj, mL):
    """With adaptation alone (load_init off), th1 within 15 % of its truth by
    the end of the first move (fast move: at t = 3 s)."""
    f = _run("offside", traj, mL)
    t_check = moving_intervals(PRESETS[traj])[0][1] if traj == "slow" else 3.0
    th1 = float(np.interp(t_check, f["t"], f["th1"]))
    truth = _true_theta(mL)[0]
    assert abs(th1 / truth - 1.0) < 0.15
    assert f["th1"].iloc[0] == 1.0  # started from "no payload"


def test_payload_picked_up_during_the_hold():
    """25 kg added at 4.8 s while the boom holds at the top of the slow move
    (``--payload 0@0,25@4.8``): the holding pressures at t = 0 cannot tell; the paper's
    bounds hold with adaptation alone and th1 finds the new payload."""
    spec = PRESETS["slow"]
    sched = PlantSchedule(payload=Schedule((0.0, 4.8), (0.0, 25.0), "step"))
    ctrl = build_controller("offside", RIG, spec)
    plant = make_plant(ctrl.plant_kind)
    pp = PlantParams(RIG, mL=0.0)
    f = Engine(plant, ctrl, pp, SimConfig()).run(plant.initial_state(spec.q0, pp),
                                                 spec.t_end, pp, schedule=sched).frame
    z1 = f["z1"].to_numpy()
    assert np.max(np.abs(z1)) < 0.01 and abs(z1[-1]) < 1e-3
    assert f["th1"].iloc[4700] == pytest.approx(1.0, abs=0.02)  # no payload before
    assert abs(f["th1"].iloc[-1] / _true_theta(25.0)[0] - 1.0) < 0.15


def test_pld_theta_gradient_by_ad_matches_finite_differences():
    th = _true_theta(10.0)
    grad = [_num(g) for g in desired_load_force_theta_gradient(*S_MD, th, RIG, G)]
    h = [1e-7, 1e-7, 1e-6]
    for i in range(3):
        a, b = list(th), list(th)
        a[i] += h[i]
        b[i] -= h[i]
        fd = (step1(*S_MD, a, RIG, G).P_Ld - step1(*S_MD, b, RIG, G).P_Ld) / (2 * h[i])
        assert grad[i] == pytest.approx(fd, rel=1e-6)


def test_controller_knows_the_valve_openings():
    """The controller's copy of the valve dynamics (driven by its own commands) against
    the plant's valve states of a closed-loop run (the plant integrates its own RK4
    substeps): the same openings within 2 mV on the fast move."""
    f = _run("offside", "fast", 25.0)
    v = f[[f"v{i}" for i in range(1, 6)]].to_numpy()
    x = np.zeros(5)
    xd = np.zeros(5)
    err = 0.0
    for k in range(len(f) - 1):
        err = max(err, float(np.max(np.abs(x - f.loc[k, ["x1", "x2", "x3", "x4", "x5"]]
                                           .to_numpy(dtype=float)))))
        xs, xds = observer_step(list(x), list(xd), list(v[k]), RIG.valve_dynamics, 1e-3)
        x, xd = np.array(xs, dtype=float), np.array(xds, dtype=float)
    assert err < 2e-3


#: Measured max |z1| within 0.3 s after switches into tracking modes, offside / constp0
#: (mrad; benchmarks/reproduction.py; docs/control.md, "Reproduction of the paper's results").
_AFTER_SWITCH_MEASURED = {("slow", 0.0): (0.076, 0.076), ("slow", 25.0): (3.564, 3.593),
                          ("fast", 0.0): (0.865, 0.815), ("fast", 25.0): (5.468, 5.490)}


@pytest.mark.parametrize("traj,mL", [pytest.param(t, m, marks=pytest.mark.xfail(
    reason=f"measured offside {a} vs constp0 {b} mrad: on the paper's four scenarios "
           "P_Lda > 0 throughout, the off-side stays P2 and the two designs differ only by "
           "its small deviation from P0 (the overrunning scenario, where the off-side moves, "
           "is tests/sim/test_overrunning.py)", strict=True))
    for (t, m), (a, b) in _AFTER_SWITCH_MEASURED.items()])
def test_offside_smaller_error_than_constp0_after_mode_changes(traj, mL):
    """Paper: smaller transient error for offside right after mode changes (max |z1| in
    the 0.3 s after each change)."""
    a = run_metrics(_run("offside", traj, mL)).max_abs_z1_after_switch
    b = run_metrics(_run("constp0", traj, mL)).max_abs_z1_after_switch
    assert a < 0.9 * b


@pytest.mark.parametrize("traj,mL", SCENARIOS)
def test_programmable_valve_saves_supply_energy(traj, mL):
    e_conv = _run("conventional", traj, mL)["E_supply"].iloc[-1]
    for name in ("offside", "constp0"):
        e = _run(name, traj, mL)["E_supply"].iloc[-1]
        assert e < 0.8 * e_conv


@pytest.mark.parametrize("traj,mL", SCENARIOS)
def test_conventional_arc_tracks(traj, mL):
    f = _run("conventional", traj, mL)
    assert f["z1"].abs().max() < 0.01
    assert set(np.unique(f["mode"])) <= {1, 4, 5}
    assert np.all(f["thp2"] == 0.0)


def test_regulation_ends_in_R3_with_valves_shut():
    f = _run("offside", "slow", 0.0)
    end = f[f.t > 11.0]
    assert np.all(end["mode"] == R3)
    assert np.all(end[["v1", "v2", "v3", "v4", "v5"]].to_numpy() == 0.0)


def _perturbed(beta_factor, k_factor, arm_factor):
    valves = tuple(dataclasses.replace(v, K=tuple(k * k_factor for k in v.K))
                   for v in RIG.valves)
    arm = dataclasses.replace(RIG.arm, Gc0=RIG.arm.Gc0 * arm_factor, Df=RIG.arm.Df * arm_factor)
    return dataclasses.replace(RIG, fluid=dataclasses.replace(
        RIG.fluid, beta=RIG.fluid.beta * beta_factor), valves=valves, arm=arm,
        friction=dataclasses.replace(RIG.friction, Tc=30.0))


#: The worst corners of benchmarks/robustness.py (all 8 corners x 2 moves x 2 payloads).
_CORNERS = {c: _perturbed(*c) for c in ((0.7, 0.85, 1.2), (0.7, 1.15, 1.2))}


@pytest.mark.parametrize("traj,mL,corner", [("fast", 25.0, (0.7, 0.85, 1.2)),
                                            ("fast", 25.0, (0.7, 1.15, 1.2)),
                                            ("slow", 25.0, (0.7, 0.85, 1.2))])
def test_offside_robust_to_model_error(traj, mL, corner):
    """Plant beta x0.7/x1.3, every flow gain x0.85/x1.15, Gc0 and Df
    x0.8/x1.2 off the controller's model, 30 N m Coulomb friction in the plant only,
    payload unknown: the paper's max |z1| < 0.01 rad (measured 6.9, 6.9 and 4.8
    mrad) and final |z1| < 1 mrad."""
    f = _run("offside", traj, mL, _CORNERS[corner])
    assert f["z1"].abs().max() < 0.01
    assert abs(f["z1"].iloc[-1]) < 1e-3

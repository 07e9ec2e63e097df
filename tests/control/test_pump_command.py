"""The pump pressure command of pvtool.control.pump_command (electronic load sensing,
docs/energy.md, "Supply models"): its pieces against hand computations on one state
(the boom's equation of motion, the orifice law written here and scipy's brentq, the
four-way valve's linked orifices), and the acceptance on the load-sensing supply in
closed loop: the four paper moves track and the programmable valve draws less supply
energy than the four-way valves.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from pvtool.control.arc import Desired, Measured, step1
from pvtool.control.gainsfile import default_toml, settings_from_dict
from pvtool.control.modes import R3, T1, T3, T5
from pvtool.control.pump_command import (
    four_way_pump_command,
    meter_in_drop,
    motion_ahead,
    programmable_pump_command,
)
from pvtool.control.registry import matched_ports
from pvtool.control.settings import ArcParams, ControllerSettings, PumpCommandSettings
from pvtool.control.trajectory import PRESETS, evaluate, switch_times
from pvtool.model.kinematics import lever_arm
from pvtool.model.rigfile import load_rig
from pvtool.sim.metrics import run_metrics
from pvtool.sim.scenario import Scenario, run_scenario

RIG = load_rig(Path(__file__).resolve().parents[2] / "data" / "rig.toml")
P0 = ControllerSettings().regulator.P0
MARGIN = RIG.supply.margin


def _rs(dP: float, dPt: float) -> float:
    """The orifice law's regularised root, written from docs/EQUATIONS.md."""
    return dP / (dP * dP + dPt * dPt) ** 0.25


def _drop(Q: float, K: float) -> float:
    """The drop (Pa) at which the gain K passes Q, by brentq on the orifice law."""
    return brentq(lambda d: K * _rs(d, RIG.dPt) - Q, 0.0, 1.0e9, xtol=1e-9, rtol=1e-14)


def _force(q: float, qd: float, qdd: float, mL: float) -> float:
    """Load force (N) that gives the boom the acceleration qdd at (q, qd) with the payload
    mL, from its equation of motion M qdd = x' F - Gc0 cos q - mL g le cos(q + psi) -
    Df qd."""
    a = RIG.arm
    M = a.Jc + mL * a.le**2
    torque = M * qdd + a.Df * qd + a.Gc0 * math.cos(q) + mL * a.g * a.le * math.cos(q + a.psi)
    return torque / float(lever_arm(q, RIG.geometry))


def _theta(mL: float) -> list[float]:
    M = RIG.arm.Jc + mL * RIG.arm.le**2
    return [RIG.arm.Jc / M, RIG.arm.Df / M, 0.0, RIG.fluid.beta, 0.0, 0.0]


def _params(ls: float = 1.0, model=RIG, **pump) -> ArcParams:
    settings = replace(ControllerSettings(), pump=PumpCommandSettings(**pump))
    return ArcParams(model, settings, 1.0e-3, ls=ls)


#: A desired state of the fast raise, its constant-jerk part (rad, rad/s, ...).
D = Desired(q_d=-0.1, qd_d=0.6, qdd_d=3.0, qddd_d=-20.0)


def _on_track(d: Desired, th, P: ArcParams, qd_err: float = 0.0):
    """Step 1 with the boom on the desired motion (``qd_err``: its velocity error)."""
    return step1(Measured(d.q_d, d.qd_d + qd_err, 0.0, 0.0), d, th, P.model,
                 P.settings.arc)


def test_motion_ahead_is_the_trajectory_a_lag_ahead() -> None:
    """Within a constant-jerk segment the extrapolation is the trajectory itself."""
    spec, T = PRESETS["fast"], 0.03
    sw = switch_times(spec)
    k = int(np.argmax(np.diff(sw)))  # the longest segment
    t = sw[k] + 0.25 * (sw[k + 1] - sw[k] - T)
    now, later = evaluate(spec, np.array([t])), evaluate(spec, np.array([t + T]))
    a = motion_ahead(Desired(now.q_d[0], now.qd_d[0], now.qdd_d[0], now.qddd_d[0]), T)
    for got, ref in ((a.q_d, later.q_d), (a.qd_d, later.qd_d), (a.qdd_d, later.qdd_d)):
        assert float(got) == pytest.approx(float(ref[0]), rel=1e-10, abs=1e-12)


def test_meter_in_drop_inverts_the_orifice_law() -> None:
    K = RIG.valves[1].K[-1]
    for Q in (0.0, 1.0e-7, 1.0e-5, 5.0e-4):
        assert float(meter_in_drop(Q, K, RIG.dPt)) == pytest.approx(_drop(Q, K), rel=1e-9,
                                                                    abs=1e-9)


def test_raise_needs_the_head_pressure_ahead_plus_the_meter_in_drop() -> None:
    """T1 with the estimates of the true 25 kg payload: P_need = (F + P0 A2)/A1 + the
    fully open v2's drop at A1 x' qd + the margin, a lag ahead; F from the boom's equation
    of motion."""
    mL, P = 25.0, _params()
    th = _theta(mL)
    T = RIG.supply.tau_p
    q = D.q_d + D.qd_d * T + D.qdd_d * T**2 / 2 + D.qddd_d * T**3 / 6
    qd = D.qd_d + D.qdd_d * T + D.qddd_d * T**2 / 2
    qdd = D.qdd_d + D.qddd_d * T
    F = _force(q, qd, qdd, mL)
    c = RIG.cylinder
    Q = c.A1 * float(lever_arm(q, RIG.geometry)) * qd
    hand = (F + P0 * c.A2) / c.A1 + _drop(Q, RIG.valves[1].K[-1]) + MARGIN
    got = programmable_pump_command(T1, D, th, _on_track(D, th, P), P)
    assert float(got.F) == pytest.approx(F, rel=1e-9)
    assert float(got.P_need) == pytest.approx(hand, rel=1e-9)
    assert float(got.P_cmd) == float(got.P_need)
    # a velocity error adds the robust part of the desired load force now
    s1 = _on_track(D, th, P, qd_err=-0.01)
    more = programmable_pump_command(T1, D, th, s1, P)
    assert float(more.F) - F == pytest.approx(float(s1.P_Ld - s1.P_Lda), rel=1e-9)
    assert float(s1.P_Ld - s1.P_Lda) > 0.0
    # the constant supply and a law switched off command nothing; the extra margin adds
    assert float(programmable_pump_command(T1, D, th, s1, _params(ls=0.0)).P_cmd) == 0.0
    assert float(programmable_pump_command(T1, D, th, s1, _params(on=False)).P_cmd) == 0.0
    extra = programmable_pump_command(T1, D, th, s1, _params(margin=1.0e5))
    assert float(extra.P_need - more.P_need) == pytest.approx(1.0e5)


def test_other_modes() -> None:
    """T3 feeds nothing; R3 at rest commands the holding head pressure plus the margin;
    T5 (lowering, rod working) the rod pressure that gives F with the head at P0 plus
    v4's drop at A2 x' |qd|."""
    th, P, c = _theta(0.0), _params(), RIG.cylinder
    low = Desired(q_d=0.1, qd_d=-0.5, qdd_d=0.0, qddd_d=0.0)
    s1 = _on_track(low, th, P)
    assert float(programmable_pump_command(T3, low, th, s1, P).P_need) == 0.0
    q, qd = 0.1 - 0.5 * RIG.supply.tau_p, -0.5
    F = _force(q, qd, 0.0, 0.0)
    Q = c.A2 * float(lever_arm(q, RIG.geometry)) * 0.5
    hand = (P0 * c.A1 - F) / c.A2 + _drop(Q, RIG.valves[3].K[-1]) + MARGIN
    assert float(programmable_pump_command(T5, low, th, s1, P).P_need) == pytest.approx(
        hand, rel=1e-9)
    rest = Desired(q_d=0.1, qd_d=0.0, qdd_d=0.0, qddd_d=0.0)
    hold = (_force(0.1, 0.0, 0.0, 0.0) + P0 * c.A2) / c.A1 + MARGIN
    got = programmable_pump_command(R3, rest, th, _on_track(rest, th, P), P)
    assert float(got.P_need) == pytest.approx(hold, rel=1e-9)


@pytest.mark.parametrize("matched", [False, True])
@pytest.mark.parametrize("d", [D, Desired(q_d=0.1, qd_d=-0.6, qdd_d=-3.0, qddd_d=20.0)],
                         ids=["extend", "retract"])
def test_four_way_passes_the_flow_fully_open(matched: bool, d: Desired) -> None:
    """At the commanded pressure (less the margin) the fully open spool's meter-in edge
    passes the head's (extend) or the rod's (retract) flow and its meter-out edge the
    other chamber's, and the chamber pressures they leave give the load force: solved
    here with the orifice law."""
    model = matched_ports(RIG) if matched else RIG
    th, P = _theta(25.0), _params(model=model)
    got = four_way_pump_command(d, th, _on_track(d, th, P), P)
    Ps = float(got.P_need) - MARGIN
    cv, c, Pt = model.conventional, model.cylinder, model.supply.Pt
    a = motion_ahead(d, RIG.supply.tau_p)
    Q1 = c.A1 * float(lever_arm(a.q_d, RIG.geometry)) * abs(float(a.qd_d))
    K, r = cv.K[-1], cv.port_ratio
    if float(a.qd_d) > 0:  # P->A meters in, B->T out
        P1, P2 = Ps - _drop(Q1, K), Pt + _drop(Q1 * c.A2 / c.A1, r * K)
    else:  # P->B meters in, A->T out
        P1, P2 = Pt + _drop(Q1, K), Ps - _drop(Q1 * c.A2 / c.A1, r * K)
    # the law ties the drops by the turbulent root; the orifice law's laminar region
    # (dPt = 10 kPa) shifts the smaller drop by a few kPa
    assert P1 * c.A1 - P2 * c.A2 == pytest.approx(float(got.F), rel=5e-3)


def test_gains_file_has_the_pump_settings() -> None:
    doc = tomllib.loads(default_toml())
    assert set(doc["pump"]) == {"on", "lead", "margin"}
    s = settings_from_dict({"gains": {"format": 1}, "pump": {"lead": 1.5, "on": False}})
    assert s.pump == PumpCommandSettings(on=False, lead=1.5)


# ------------------------------------------------------------------ closed loop

MOVES = [(t, m) for t in ("slow", "fast") for m in (0.0, 25.0)]
CONTROLLERS = ("offside", "conventional", "conventional-matched")


@pytest.fixture(scope="module")
def ls_runs():
    """The four paper moves on the load-sensing supply with the pump command, the
    programmable valve and both four-way valves."""
    out = {}
    for move, mL in MOVES:
        for ctrl in CONTROLLERS:
            sc = Scenario(model=RIG, trajectory=PRESETS[move], payload=mL, controller=ctrl,
                          supply="load-sensing")
            f = run_scenario(sc).frame
            out[(move, mL, ctrl)] = (f, run_metrics(f))
    return out


def test_load_sensing_acceptance(ls_runs) -> None:
    """Acceptance: max |z1| within 10 mrad (programmable valve) and 20 mrad (four-way
    valves); the programmable valve draws less supply energy than either four-way valve
    on every move; the energy balance closes to 0.5 %; the pump is commanded and never
    delivers more than Q_max beyond its line's discharge."""
    Q_max = RIG.supply.Q_max
    for move, mL in MOVES:
        E = {}
        for ctrl in CONTROLLERS:
            f, m = ls_runs[(move, mL, ctrl)]
            z1 = float(np.abs(f["z1"]).max())
            assert z1 < (10e-3 if ctrl == "offside" else 20e-3), (move, mL, ctrl, z1)
            assert m.energy_balance_error < 0.005, (move, mL, ctrl)
            # the command, not the hydraulic load sense, sets the pump's reference at times
            assert (f["P_ref"] > f["P_fed"] + MARGIN + 1.0).any(), (move, mL, ctrl)
            assert f["Qs"].max() < 1.1 * Q_max, (move, mL, ctrl)
            E[ctrl] = float(f["E_supply"].iloc[-1])
        assert E["offside"] < min(E["conventional"], E["conventional-matched"]), (move, mL, E)

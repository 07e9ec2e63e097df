"""Anti-cavitation check valves from tank to each chamber: the flow law, the rig schema
(optional table, defaults, checks), a chamber driven towards vacuum (it stays on the
check valve's law, the make-up flow appears in the mass balance, checked here from the
logged flows and pressures independently of the plant code), the energy bookkeeping and
the stiffness bound."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pandas as pd
import pytest

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.errors import InputError
from pvtool.model.params import CheckValves, Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig, rig_from_dict, rig_to_toml, save_rig
from pvtool.model.valves import check_valve_flow
from pvtool.sim.engine import Engine
from pvtool.sim.reference import simulate_reference
from pvtool.tomlfile import read_toml

#: Lowering on v1 alone (head -> tank) with the rod side shut: the boom falls under its
#: load and the expanding rod chamber can only be filled through its check valve.
LOWER_ON_V1 = CommandSchedule((0.0, 0.1, 0.9), ((0, 0, 0, 0, 0), (3.5, 0, 0, 0, 0),
                                               (0, 0, 0, 0, 0)))
Q_START = 0.3  # rad


def test_flow_law_for_numbers_arrays_and_symbols() -> None:
    cv = CheckValves(P_crack=0.4e5, G=2e-8)
    assert check_valve_flow(-0.3e5, 0.0, cv) == 0.0  # above tank - cracking: shut
    assert check_valve_flow(-0.4e5, 0.0, cv) == 0.0
    assert check_valve_flow(-0.5e5, 0.0, cv) == pytest.approx(2e-8 * 0.1e5)
    assert check_valve_flow(0.5e5, 1e5, cv) == pytest.approx(2e-8 * 0.1e5)  # tank at 1 bar
    P = np.array([1e6, 0.0, -0.6e5])
    assert np.allclose(check_valve_flow(P, 0.0, cv), [0.0, 0.0, 2e-8 * 0.2e5])
    x = ca.SX.sym("P")
    f = ca.Function("f", [x], [check_valve_flow(x, 0.0, cv)])
    assert float(f(-0.6e5)) == pytest.approx(4e-4) and float(f(1e5)) == 0.0


def test_rig_files_without_the_table_load_with_the_defaults(rig: Rig, tmp_path) -> None:
    assert rig.check_valves == CheckValves()  # data/rig.toml states the defaults
    assert 0.3e5 <= rig.check_valves.P_crack <= 0.5e5 and rig.check_valves.G > 0
    text = rig_to_toml(rig)
    assert "[check_valves]" in text
    old = text.split("[check_valves]")[0]  # a file written before the table existed
    path = tmp_path / "old.toml"
    path.write_text(old)
    assert load_rig(path) == rig
    other = dataclasses.replace(rig, check_valves=CheckValves(P_crack=0.5e5, G=0.0))
    save_rig(other, tmp_path / "none.toml")
    assert load_rig(tmp_path / "none.toml").check_valves == CheckValves(0.5e5, 0.0)


@pytest.mark.parametrize("key,value,needle", [
    ("G", -1e-9, "check_valves.G"), ("P_crack", -1.0, "check_valves.P_crack"),
    ("G", "big", "check_valves.G must be a number"), ("Gx", 1.0, "check_valves.Gx")])
def test_bad_check_valve_values_name_the_key(rig: Rig, tmp_path, key, value, needle) -> None:
    path = tmp_path / "rig.toml"
    save_rig(rig, path)
    doc = read_toml(path)
    doc["check_valves"][key] = value
    with pytest.raises(InputError, match=needle):
        rig_from_dict(doc, str(path))


@pytest.fixture(scope="module")
def lowering(rig: Rig) -> tuple[pd.DataFrame, Engine, np.ndarray, PlantParams]:
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=25.0)
    eng = Engine(plant, OpenLoopController(LOWER_ON_V1), pp)
    x0 = plant.initial_state(Q_START, pp)
    return eng.run(x0, 2.0, pp).frame, eng, x0, pp


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (y[1:] + y[:-1]))])


def _stieltjes(V: np.ndarray, P: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * (V[1:] + V[:-1]) * np.diff(P))])


def test_chamber_driven_towards_vacuum_stays_on_the_check_valve(rig: Rig, lowering) -> None:
    f = lowering[0]
    cv, Pt, c = rig.check_valves, rig.supply.Pt, rig.cylinder
    flowing = f.Qc2 > 0
    assert flowing.sum() > 500, "the rod chamber must be fed by its check valve"
    assert (f.Qc1 == 0).all()
    # the chamber pressure is the check valve's: P2 = Pt - P_crack - Qc2 / G, and never
    # below what the full swept flow of the rod chamber would need
    np.testing.assert_allclose(f.P2[flowing], Pt - cv.P_crack - f.Qc2[flowing] / cv.G,
                               rtol=1e-9)
    swept = c.A2 * f.xp.max() * np.abs(f.qd).max()
    assert f.P2.min() >= Pt - cv.P_crack - swept / cv.G
    assert f.P2.min() > -1e5 and (f.P2[~flowing] >= Pt - cv.P_crack - 1e-6).all()
    # the supply valves are shut: the make-up oil comes from tank, not from the supply
    assert (f.Qs == 0).all() and f.E_supply.iloc[-1] == 0.0


def test_make_up_flow_closes_the_mass_balance(rig: Rig, lowering) -> None:
    """Per chamber, from the logged signals only: int (valve flows + make-up) dt =
    A dx_L + int V/beta dP (Eq. (3) integrated), with the make-up flow a real share."""
    f = lowering[0]
    c, beta = rig.cylinder, rig.fluid.beta
    t = f.t.to_numpy()
    dx = (f.x_L - f.x_L.iloc[0]).to_numpy()
    valves1 = (f.Qv2 - f.Qv1 - f.Qv3).to_numpy()
    valves2 = (-f.Qv3 - f.Qv4 + f.Qv5).to_numpy()  # out of the rod chamber
    in1 = _cumtrapz(valves1 + f.Qc1.to_numpy(), t)
    out2 = _cumtrapz(valves2 - f.Qc2.to_numpy(), t)
    comp1 = _stieltjes(f.V1.to_numpy(), f.P1.to_numpy()) / beta
    comp2 = _stieltjes(f.V2.to_numpy(), f.P2.to_numpy()) / beta
    scale2 = np.abs(c.A2 * dx).max()
    res1 = np.abs(in1 - c.A1 * dx - comp1).max() / np.abs(c.A1 * dx).max()
    res2 = np.abs(out2 - c.A2 * dx + comp2).max() / scale2
    assert res1 < 5e-3 and res2 < 5e-3, (res1, res2)
    makeup = _cumtrapz(f.Qc2.to_numpy(), t)[-1]
    assert makeup > 0.5 * scale2, "most of the rod chamber's oil came through the check valve"
    # without the make-up term the rod balance is off by that volume
    bad = np.abs(_cumtrapz(valves2, t) - c.A2 * dx + comp2).max() / scale2
    assert bad > 0.5
    # the plant's own integral of Q2 is the same balance (Vin2 includes -Qc2)
    assert np.abs(f.Vin2.to_numpy() - out2).max() < 1e-3 * scale2


def test_energy_bookkeeping_includes_the_check_valves(rig: Rig, lowering) -> None:
    """No supply energy; the throttling loss includes (Pt - P) Qc: with Pt = 0,
    0 = W_mech + E_thr + int (P1 V1 dP1 + P2 V2 dP2) / beta."""
    f = lowering[0]
    beta, Pt = rig.fluid.beta, rig.supply.Pt
    assert Pt == 0.0
    e = f.iloc[-1]
    work = (_stieltjes((f.P1 * f.V1).to_numpy(), f.P1.to_numpy())[-1]
            + _stieltjes((f.P2 * f.V2).to_numpy(), f.P2.to_numpy())[-1]) / beta
    assert abs(e.W_mech + e.E_thr + work) < 1e-3 * abs(e.W_mech)
    thr_check = _cumtrapz(((Pt - f.P2) * f.Qc2).to_numpy(), f.t.to_numpy())[-1]
    assert thr_check > 0
    drops = {1: f.P1 - Pt, 3: f.P1 - f.P2, 5: f.P2 - Pt}
    P_valves = sum(dp * f[f"Qv{i}"] for i, dp in drops.items())
    assert np.allclose(f.P_thr, P_valves + (Pt - f.P1) * f.Qc1 + (Pt - f.P2) * f.Qc2,
                       rtol=1e-9, atol=1e-9)
    assert f.P_thr.min() >= -1e-9


def test_stiffness_bound_counts_an_open_check_valve(rig: Rig, lowering) -> None:
    f, eng, x0, pp = lowering
    plant = eng.plant
    c, beta, G = rig.cylinder, rig.fluid.beta, rig.check_valves.G
    k = int(np.flatnonzero(f.Qc2 > 0)[len(np.flatnonzero(f.Qc2 > 0)) // 2])
    x = np.zeros(plant.n_x)
    for i, name in enumerate(plant.state_names):
        if name in f:
            x[i] = f[name].iloc[k]
    u = [float(f[f"v{i}"].iloc[k]) for i in range(1, 6)] + [float(f["P_cmd"].iloc[k])]
    dx = np.array(plant.derivative(x, u, pp), dtype=float)
    lam = float(plant.stiffness_bound(x, u, pp, dx, 1e-3))
    V2 = c.Vh2 - c.A2 * f.x_L.iloc[k]
    # the Gershgorin row of P2 with the check valve (V2 here from the logged x_L: equal
    # to the plant's to rounding)
    assert lam >= beta / V2 * G * (1.0 - 1e-12)
    # far above cracking and not falling, it does not count
    x_hi = x.copy()
    x_hi[3] = 2e6
    dx_hi = np.zeros_like(dx)
    assert float(plant.stiffness_bound(x_hi, [0.0] * 6, pp, dx_hi, 1e-3)) < beta / V2 * G
    # the periods with the check valve open got the substeps it needs
    assert (f.n_sub[f.Qc2 > 0] * 1.0 >= beta / f.V2[f.Qc2 > 0] * G * 1e-3).all()


def test_engine_matches_reference_with_the_check_valve_open(rig: Rig, lowering) -> None:
    f, eng, x0, pp = lowering
    ref = simulate_reference(eng, x0, 1.2, pp).frame
    n = len(ref)
    assert np.abs(f.q[:n] - ref.q).max() < 1e-5
    assert np.abs(f.P2[:n] - ref.P2).max() < 1e-3 * rig.supply.Ps
    assert np.abs(f.Qc2[:n] - ref.Qc2).max() < 0.01 * f.Qc2.max()

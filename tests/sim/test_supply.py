"""The supply models and the energy accounting (docs/energy.md, "Supply models" and
"Energy terms").

Checked against computations that do not share the code under test: the load-sensing
pump's pressure against the closed-form first-order response; the supply energy and the
energy balance re-integrated (trapezoid) from the logged pressures and flows of the CSVs,
not from the plant's quadratures; the matched four-way valve against its defining
pressure relation; the conventional valve's simulated load-sensing energy against the
paper's anticipated figure.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.control.registry import controller_names, matched_ports, matrix_controllers
from pvtool.control.trajectory import PRESETS
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig
from pvtool.model.valves import conventional_valve_flows
from pvtool.sim.engine import Engine
from pvtool.sim.matrix import MatrixSpec, overrunning_case, run_matrix

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"


def _ls(rig):
    return replace(rig, supply=replace(rig.supply, model="load-sensing"))


def test_pump_pressure_is_a_first_order_lag(rig, tmp_path):
    """Valves shut, the pump started at 3 MPa: Pp(t) = P_sb + (Pp0 - P_sb) e^(-t/tau)."""
    r = _ls(rig)
    plant = make_plant("programmable")
    pp = PlantParams(r)
    assert pp.ls == 1.0
    x0 = plant.initial_state(-0.2, pp)
    assert x0[plant.i_Pp] == r.supply.P_standby  # nothing fed: standby
    x0[plant.i_Pp] = 3.0e6
    ctrl = OpenLoopController(CommandSchedule((0.0,), ((0.0,) * 5,)))
    f = Engine(plant, ctrl, pp).run(x0, 0.2, pp).frame
    sp = r.supply
    exact = sp.P_standby + (3.0e6 - sp.P_standby) * np.exp(-f["t"].to_numpy() / sp.tau_p)
    assert np.max(np.abs(f["Pp"].to_numpy() - exact)) < 1e-3 * 3.0e6
    # the constant supply keeps Pp = Ps exactly
    pc = PlantParams(rig)
    fc = Engine(plant, ctrl, pc).run(plant.initial_state(-0.2, pc), 0.05, pc).frame
    assert np.all(fc["Pp"].to_numpy() == rig.supply.Ps)


def test_pump_line_check_valve_blocks_backflow(rig):
    """A load-sensing pump at standby, v2 open onto a head chamber at 3 MPa: no flow back
    into the pump (the pump line's check valve)."""
    plant = make_plant("programmable")
    pp = PlantParams(_ls(rig))
    x = plant.initial_state(-0.2, pp)
    x[2], x[5] = 3.0e6, 6.0  # P1, opening of v2 (V, above its deadband)
    s = plant.signals(x, np.zeros(plant.n_u), pp)
    assert float(s["Qv2"]) == 0.0
    assert float(s["P_fed"]) == 3.0e6  # the open v2 senses the head chamber
    assert float(s["P_ref"]) == pytest.approx(3.0e6 + rig.supply.margin)
    assert float(s["dPp"]) > 0.0


def test_matched_ports_balance_the_drops(rig):
    """With B-port gain A2/A1 of the A-port's, an extending cylinder (Q1/Q2 = A1/A2 at
    steady speed) has Ps - P1 = P2 - Pt: check it from the flow law."""
    m = matched_ports(rig)
    c = m.cylinder
    assert m.conventional.port_ratio == pytest.approx(c.A2 / c.A1)
    Ps, Pt = rig.supply.Ps, rig.supply.Pt
    P1, P2 = 4.0e6, Pt + (Ps - 4.0e6)  # equal drops across P->A and B->T
    Qv = conventional_valve_flows(P1, P2, Ps, Pt, 6.0, m.conventional, m.dPt)
    assert Qv[1] / Qv[4] == pytest.approx(c.A1 / c.A2, rel=1e-12)  # Q_A / Q_B
    sym = conventional_valve_flows(P1, P2, Ps, Pt, 6.0, rig.conventional, rig.dPt)
    assert sym[1] / sym[4] == pytest.approx(1.0, rel=1e-12)


def _reintegrate(frame: pd.DataFrame, Pt: float = 0.0) -> dict[str, float]:
    """Energy terms from the logged signals by the trapezoid rule (independent of the
    plant's quadratures)."""
    t = frame["t"].to_numpy()

    def integral(y):
        y = np.asarray(y, dtype=float)
        return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))
    P1, P2, Pp = (frame[k].to_numpy() for k in ("P1", "P2", "Pp"))
    Qv = [frame[f"Qv{i}"].to_numpy() for i in range(1, 6)]
    drops = (P1 - Pt, Pp - P1, P1 - P2, Pp - P2, P2 - Pt)
    thr = sum(integral(d * q) for d, q in zip(drops, Qv, strict=True))
    thr += integral((Pt - P1) * frame["Qc1"] + (Pt - P2) * frame["Qc2"])
    return {"supply": integral((Pp - Pt) * frame["Qs"]),
            "mech": integral(frame["P_mech"]), "thr": thr,
            "comp": integral(frame["P_comp"])}


@pytest.fixture(scope="module")
def supply_matrix(tmp_path_factory):
    """The slow move with 25 kg and the overrunning load, every matrix controller, on
    both supplies."""
    out = tmp_path_factory.mktemp("supply")
    rig = load_rig(RIG)
    res = run_matrix(MatrixSpec(rig, (PRESETS["slow"],), model_path=RIG, payloads=(25.0,),
                                cases=(overrunning_case(PRESETS["slow"]),)), out)
    return out, res


def test_matrix_runs_every_supply_and_baseline(supply_matrix):
    out, res = supply_matrix
    doc = json.loads((out / "metrics.json").read_text())
    got = {(r["scenario"], r["controller"], r["supply"]) for r in doc["runs"]}
    assert len(got) == 2 * 2 * len(matrix_controllers())
    assert {s for _, _, s in got} == {"constant", "load-sensing"}
    assert {c for _, c, _ in got} == set(matrix_controllers())


def test_supply_energy_from_the_csv_matches_metrics(supply_matrix):
    """Acceptance: the supply energy re-integrated from the CSV's Pp and Qs columns
    matches metrics.json within 0.1 %."""
    out, _ = supply_matrix
    doc = json.loads((out / "metrics.json").read_text())
    for r in doc["runs"]:
        frame = pd.read_csv(out / r["file"])
        E = _reintegrate(frame)["supply"]
        assert r["metrics"]["E_supply"] == pytest.approx(E, rel=1e-3), r["label"]


def test_energy_balance_closes_on_every_run(supply_matrix):
    """Acceptance: supply = work + losses + stored within 0.5 %, from the plant's
    quadratures (metrics.json) and again from the logged signals."""
    out, _ = supply_matrix
    doc = json.loads((out / "metrics.json").read_text())
    for r in doc["runs"]:
        m = r["metrics"]
        assert m["energy_balance_error"] < 0.005, r["label"]
        run = next(p for p in m["energy_phases"] if p["phase"] == "run")
        parts = sum(run[k] for k in ("W_mech", "E_thr1", "E_thr2", "E_thr3", "E_thr4",
                                     "E_thr5", "E_thr_check", "E_compw"))
        assert abs(run["E_supply"] - parts) < 0.005 * run["E_supply"], r["label"]
        e = _reintegrate(pd.read_csv(out / r["file"]))
        resid = e["supply"] - (e["mech"] + e["thr"] + e["comp"])
        assert abs(resid) < 0.005 * e["supply"], (r["label"], e)
        # the phases add up to the run
        for k in ("E_supply", "W_mech", "E_compw", "V_regen"):
            total = sum(p[k] for p in m["energy_phases"] if p["phase"] != "run")
            assert total == pytest.approx(run[k], rel=1e-9, abs=1e-9), (r["label"], k)


def test_conventional_ls_energy_below_its_anticipated_figure(supply_matrix):
    """Acceptance: simulating the load-sensing pump removes the bias of the paper's
    after-the-fact figure against the conventional valve, on every scenario."""
    _, res = supply_matrix
    by = {(r.scenario, r.controller): r.metrics for r in res.runs}
    for r in res.runs:
        if r.supply == "load-sensing" and r.controller.startswith("conventional"):
            const = by[(r.scenario.removesuffix("_ls"), r.controller)]
            assert r.metrics.E_supply < const.E_ls_anticipated, r.label


def test_lowering_draws_no_supply_on_the_programmable_valve(supply_matrix):
    """The paper's claim on either supply: the slow move's lowering runs in T3 (no
    supply flow), so the lower phase's supply energy is (nearly) zero."""
    _, res = supply_matrix
    for r in res.runs:
        if r.controller == "offside" and "overrunning" not in r.scenario:
            lower = r.metrics.phase("lower")
            assert lower is not None and lower.E_supply < 0.01 * r.metrics.E_supply
            assert lower.V_regen > 0.0 and lower.dE_pot < 0.0


@pytest.mark.parametrize("controller", controller_names())
def test_simulate_load_sensing_runs_every_controller(controller, tmp_path):
    """Acceptance: ``pvtool simulate --supply load-sensing`` for every controller; the CSV
    has the pump pressure and flow, and re-integrating them gives the supply energy the
    run reports."""
    out = tmp_path / "run.csv"
    res = CliRunner().invoke(app, ["simulate", "--model", str(RIG), "--trajectory", "slow",
                                   "--payload", "25", "--controller", controller,
                                   "--supply", "load-sensing", "--out", str(out)])
    assert res.exit_code == 0, res.output
    frame = pd.read_csv(out, comment="#")
    assert {"Pp", "Qs", "E_supply"} <= set(frame.columns)
    assert "supply load-sensing" in out.read_text().splitlines()[0]
    assert frame["Pp"].max() < load_rig(RIG).supply.Ps  # the pump follows the load
    E = _reintegrate(frame)["supply"]
    assert frame["E_supply"].iloc[-1] == pytest.approx(E, rel=1e-3)
    assert f"E_supply = {E / 1e3:.3g} kJ" in res.output


def test_bad_supply_option_and_rig_keys(tmp_path):
    res = CliRunner().invoke(app, ["simulate", "--model", str(RIG), "--supply", "pump",
                                   "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "--supply pump" in res.output
    text = RIG.read_text()
    for old, new, key in (('model = "constant"', 'model = "ls"', "supply.model"),
                          ("margin = 5.0e5", "margin = -1.0", "supply.margin"),
                          ("tau_p = 0.03", "tau_p = 0.0", "supply.tau_p")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace(old, new, 1))
        res = CliRunner().invoke(app, ["simulate", "--model", str(bad), "--out",
                                       str(tmp_path / "y.csv")])
        assert res.exit_code == 2 and key in res.output and "Traceback" not in res.output
    # a rig file written before the load-sensing keys: they take their defaults
    old = tmp_path / "old.toml"
    lines = [ln for ln in text.splitlines() if not ln.startswith(
        ("model =", "margin =", "tau_p =", "P_standby =", "P_max ="))]
    old.write_text("\n".join(lines) + "\n")
    r = load_rig(old)
    assert r.supply.model == "constant" and r.supply.P_max == r.supply.Ps

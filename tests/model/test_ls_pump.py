"""The load-sensing pump of pvtool.model.supply in the plant (docs/energy.md, "Supply
models"): it follows the controller's pressure command with its lag, the hydraulic load
sense is the command's lower limit, and it delivers at most Q_max.

Checked against computations that do not share the code under test: the closed-form
first-order response; the steady state of a flow-limited pump feeding a chamber drained
to tank, from the orifice law written here and scipy's brentq; the eigenvalues of the
plant's Jacobian against the stiffness bound.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from pvtool.control.base import Controller
from pvtool.control.openloop import NoParams
from pvtool.errors import InputError
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig
from pvtool.model.supply import pump_pressure_rate, pump_reference
from pvtool.sim.engine import Engine

RIG_TOML = Path(__file__).resolve().parents[2] / "data" / "rig.toml"


class _Commands(Controller):
    """Holds fixed commands: the valve commands (V) and a pump pressure command (Pa)."""

    name = "fixed-commands"

    def __init__(self, valves: tuple[float, ...], P_cmd: float) -> None:
        self.u = (*valves, P_cmd)

    @property
    def params(self) -> NoParams:
        return NoParams()

    def step(self, t, y, c, w, P):
        return [0.0 * t + v for v in self.u], [], {}

    def exogenous(self, t):
        return np.zeros((0, len(t)))

    def structure_key(self) -> str:
        return f"{super().structure_key()}:{self.u}"


def _ls(rig: Rig, **supply) -> Rig:
    return replace(rig, supply=replace(rig.supply, model="load-sensing", **supply))


def _run(rig: Rig, valves: tuple[float, ...], P_cmd: float, t_end: float, q0: float = -0.2,
         Pp0: float | None = None):
    plant = make_plant("programmable")
    pp = PlantParams(rig)
    x0 = plant.initial_state(q0, pp)
    if Pp0 is not None:
        x0[plant.i_Pp] = Pp0
    return Engine(plant, _Commands(valves, P_cmd), pp).run(x0, t_end, pp).frame


def _rs(dP: float, dPt: float) -> float:
    """The orifice law's regularised root, written from docs/EQUATIONS.md."""
    return dP / (dP * dP + dPt * dPt) ** 0.25


def test_pump_follows_its_command_with_the_lag(rig: Rig) -> None:
    """Valves shut, a 3 MPa command from standby: Pp(t) = P_cmd + (P_sb - P_cmd) e^(-t/tau),
    and P_cmd is logged as a command column."""
    r = _ls(rig)
    P_cmd, sp = 3.0e6, r.supply
    f = _run(r, (0.0,) * 5, P_cmd, 0.2)
    exact = P_cmd + (sp.P_standby - P_cmd) * np.exp(-f["t"].to_numpy() / sp.tau_p)
    assert np.max(np.abs(f["Pp"].to_numpy() - exact)) < 1e-4 * P_cmd
    assert np.all(f["P_cmd"] == P_cmd) and np.all(f["P_ref"] == P_cmd)
    # the constant supply ignores the command
    fc = _run(rig, (0.0,) * 5, P_cmd, 0.05)
    assert np.all(fc["Pp"].to_numpy() == rig.supply.Ps)


def test_hydraulic_load_sense_is_the_lower_limit(rig: Rig) -> None:
    sp = _ls(rig).supply
    P_fed = np.array([0.0, 2.0e6, 2.0e6, 2.0e6, 2.0e6])
    P_cmd = np.array([0.0, 0.0, 2.2e6, 4.0e6, 9.0e6])
    got = pump_reference(P_fed, sp, P_cmd)
    # standby, the load sense, the load sense above a low command, the command, relief
    assert got.tolist() == [sp.P_standby, 2.5e6, 2.5e6, 4.0e6, sp.P_max]
    # in the plant: v2 open onto the head chamber, the pump commanded below its pressure
    plant = make_plant("programmable")
    pp = PlantParams(_ls(rig))
    x = plant.initial_state(-0.2, pp)
    x[5] = 6.0  # opening of v2 (V)
    s = plant.signals(x, [0.0, 8.0, 0.0, 0.0, 0.0, 1.0e6], pp)
    assert float(s["P_ref"]) == pytest.approx(x[2] + sp.margin)
    s = plant.signals(x, [0.0, 8.0, 0.0, 0.0, 0.0, 5.0e6], pp)
    assert float(s["P_ref"]) == 5.0e6


def test_flow_limit_rate(rig: Rig) -> None:
    """Beyond Q_max the pressure falls at beta/V_line (Q_max - Qs); below it the lag."""
    sp = _ls(rig).supply
    beta = rig.fluid.beta
    lag = pump_pressure_rate(1.0e6, 0.0, sp, 1.0, 4.0e6, 0.5 * sp.Q_max, beta)
    assert lag == pytest.approx((4.0e6 - 1.0e6) / sp.tau_p)
    over = pump_pressure_rate(1.0e6, 0.0, sp, 1.0, 4.0e6, 1.5 * sp.Q_max, beta)
    assert over == pytest.approx(-beta / sp.V_line * 0.5 * sp.Q_max)
    unlimited = replace(sp, Q_max=float("inf"))
    assert pump_pressure_rate(1.0e6, 0.0, unlimited, 1.0, 4.0e6, 1.0, beta) == lag
    assert pump_pressure_rate(1.0e6, 0.0, sp, 0.0, 4.0e6, 1.0, beta) == 0.0


@pytest.fixture(scope="module")
def flow_limited(rig):
    """v2 and v1 fully open (supply -> head -> tank), the pump commanded to its relief
    setting: it can deliver only Q_max. The boom's inertia is made huge so that it does
    not move in the 0.3 s and the valve flows are the whole story."""
    r = _ls(replace(rig, arm=replace(rig.arm, Jc=1.0e8)))
    full = (r.valves[0].v_max, r.valves[1].v_max, 0.0, 0.0, 0.0)
    return r, _run(r, full, r.supply.P_max, 0.3)


def test_flow_limit_steady_state(flow_limited) -> None:
    """The steady pump and head pressures: K_full rs(P1 - Pt) = Q_max through v1 and
    K_full rs(Pp - P1) = Q_max through v2, solved here with brentq."""
    r, f = flow_limited
    sp, dPt = r.supply, r.dPt
    K1, K2 = r.valves[0].K[-1], r.valves[1].K[-1]
    P1 = sp.Pt + brentq(lambda d: K1 * _rs(d, dPt) - sp.Q_max, 0.0, 1.0e8)
    Pp = P1 + brentq(lambda d: K2 * _rs(d, dPt) - sp.Q_max, 0.0, 1.0e8)
    assert Pp < 0.5 * sp.P_max  # far below the reference: the flow limit holds it
    end = f.iloc[-1]
    assert end["Qs"] == pytest.approx(sp.Q_max, rel=1e-4)
    assert end["Pp"] == pytest.approx(Pp, rel=1e-3)
    assert end["P1"] == pytest.approx(P1, rel=1e-3)
    # above the limit only while the line discharges (its pressure falling)
    over = (f["Qs"] > sp.Q_max * (1.0 + 1e-9)).to_numpy()[:-1]
    assert over.any() and np.all(np.diff(f["Pp"].to_numpy())[over] < 0.0)
    assert abs(end["q"] - f["q"].iloc[0]) < 1e-6
    # without the limit the pump reaches its reference (relief) and passes far more
    g = _run(replace(r, supply=replace(sp, Q_max=float("inf"))),
             (r.valves[0].v_max, r.valves[1].v_max, 0.0, 0.0, 0.0), sp.P_max, 0.3)
    assert g["Pp"].iloc[-1] == pytest.approx(sp.P_max, rel=1e-3)
    assert g["Qs"].iloc[-1] > 1.3 * sp.Q_max


def test_stiffness_bound_covers_the_flow_limited_pump(flow_limited) -> None:
    """At the flow-limited steady state the plant's Jacobian has its fastest eigenvalue
    within the stiffness bound, which the pump line's row sets there."""
    r, f = flow_limited
    plant = make_plant("programmable")
    pp = PlantParams(r)
    x = np.array([f[n].iloc[-1] if n in f else 0.0 for n in plant.state_names])
    u = [float(f[f"v{i}"].iloc[-1]) for i in range(1, 6)] + [float(f["P_cmd"].iloc[-1])]
    xs, us = ca.SX.sym("x", plant.n_x), ca.SX.sym("u", plant.n_u)
    J = ca.Function("J", [xs, us], [ca.jacobian(ca.vertcat(*plant.derivative(xs, us, pp)),
                                                  xs)])
    lam = np.max(np.abs(np.linalg.eigvals(np.asarray(J(x, u)))))
    dx = np.array(plant.derivative(x, u, pp), dtype=float)
    bound = float(plant.stiffness_bound(x, u, pp, dx, 1e-3))
    assert lam <= bound
    sp = r.supply
    # the chambers' and the line's rows alone, without the coupling through the supply
    # valve, would miss it
    V1 = f["V1"].iloc[-1]
    slope = [K * 0.5 / np.sqrt(dp) for K, dp in ((r.valves[0].K[-1], x[2] - sp.Pt),
                                                  (r.valves[1].K[-1], x[plant.i_Pp] - x[2]))]
    assert lam > r.fluid.beta / V1 * sum(slope) * 1.01
    assert lam > r.fluid.beta / sp.V_line * slope[1] * 1.01


def test_rig_file_flow_limit_keys(tmp_path, rig: Rig) -> None:
    """Q_max and V_line: absent, the defaults (no limit); inf accepted; refused <= 0."""
    text = RIG_TOML.read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith(("Q_max =", "V_line ="))]
    old = tmp_path / "old.toml"
    old.write_text("\n".join(lines) + "\n")
    assert load_rig(old).supply.Q_max == float("inf")
    assert rig.supply.Q_max == pytest.approx(18e-6 * 1800 / 60)  # 18 cm^3 x 1800 rpm
    inf = tmp_path / "inf.toml"
    inf.write_text(text.replace("Q_max = 5.4e-4", "Q_max = inf"))
    assert load_rig(inf).supply.Q_max == float("inf")
    for bad, key in (("Q_max = 0.0", "supply.Q_max"), ("Q_max = 54.0", "supply.Q_max")):
        p = tmp_path / "bad.toml"
        p.write_text(text.replace("Q_max = 5.4e-4", bad))
        with pytest.raises(InputError, match=key):
            load_rig(p)

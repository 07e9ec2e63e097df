"""The energy floor (docs/energy.md, "Energy floor") on a short move: its schedule,
re-simulated open loop with the engine, tracks within the floor's 1 mrad and uses no more
supply energy than any of the matrix's controllers on the same move; and it is not below
the supply volume a raise in full regeneration needs (an independent bound from Eqs.
(3)-(4), not the optimiser)."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.control import registry
from pvtool.control.registry import matrix_controllers
from pvtool.control.trajectory import TrajectorySpec
from pvtool.errors import InputError
from pvtool.model.plant import make_plant
from pvtool.sim.floor import (
    FloorSettings,
    core_states,
    interval_function,
    resimulate,
    solve_floor,
)
from pvtool.sim.metrics import run_metrics
from pvtool.sim.scenario import Scenario, run_scenario

#: A short raise, hold and lowering (0.04 rad at up to 0.3 rad/s, 1.2 s), 25 kg.
MOVE = TrajectorySpec(name="short", q0=-0.2, dq=0.04, vmax=0.3, amax=1.5, jmax=20.0,
                      t_up=0.1, t_down=0.6, t_end=1.2)
PAYLOAD = 25.0
SETTINGS = FloorSettings(max_iter=300, starts=("regeneration",))


@pytest.fixture(scope="module")
def floor(rig):
    return solve_floor(Scenario(model=rig, trajectory=MOVE, payload=PAYLOAD), SETTINGS)


@pytest.fixture(scope="module")
def controller_energy(rig):
    out = {}
    for name in registry.matrix_controllers():
        run = run_scenario(Scenario(model=rig, trajectory=MOVE, payload=PAYLOAD,
                                    controller=name))
        out[name] = run_metrics(run.frame).E_supply
    return out


def test_resimulation_tracks_within_tolerance(floor):
    assert floor.max_error_nodes <= SETTINGS.tolerance
    assert floor.max_error_resim <= SETTINGS.tolerance


def test_floor_at_most_every_controller(floor, controller_energy):
    assert set(controller_energy) == set(matrix_controllers())
    for name, E in controller_energy.items():
        assert floor.E_resim <= E, name


def test_floor_at_least_the_regeneration_limit(floor, rig):
    """The supply volume of a raise is at least (A1 - A2) dx_L less what the chambers'
    compressed oil gives back (Eqs. (3)-(4): Qs = Q1 - Q2 + Qv1 + Qv5 - Qc1 - Qc2, and
    Qv1, Qv5 >= 0, Qc = 0 while both chambers stay above the check valves' cracking
    pressure Pt - P_crack, and
    int Q1 - Q2 dt = (A1 - A2) dx_L + int V1 dP1 + V2 dP2 dt / beta): even a raise in
    full regeneration needs Ps (A1 - A2) dx_L from a constant supply. Checked on the
    engine's re-simulation of the floor's schedule."""
    sc = Scenario(model=rig, trajectory=MOVE, payload=PAYLOAD)
    fr = resimulate(sc, floor.schedule).frame
    c = rig.cylinder
    up = np.flatnonzero(fr["qd_d"].to_numpy() > 0.0)
    i0, i1 = up[0], up[-1] + 1
    crack = rig.supply.Pt - rig.check_valves.P_crack  # the check valves stay shut above
    assert fr["P1"].iloc[i0:i1].min() > crack
    assert fr["P2"].iloc[i0:i1].min() > crack
    assert (fr["Qc1"].iloc[i0:i1] == 0.0).all() and (fr["Qc2"].iloc[i0:i1] == 0.0).all()
    dx_L = fr["x_L"].iloc[i1] - fr["x_L"].iloc[i0]
    # int V dP = [V P] - int P dV >= -V(0) P(0) - max P * A * (travel of x_L)
    sl = slice(i0, i1 + 1)
    travel = np.abs(np.diff(fr["x_L"].iloc[sl].to_numpy())).sum()
    give_back = (fr["V1"].iloc[i0] * fr["P1"].iloc[i0] + fr["V2"].iloc[i0] * fr["P2"].iloc[i0]
                 + (fr["P1"].iloc[sl].max() * c.A1 + fr["P2"].iloc[sl].max() * c.A2) * travel
                 ) / rig.fluid.beta
    Vs_min = (c.A1 - c.A2) * dx_L - give_back
    assert Vs_min > 0.0
    E_raise = fr["E_supply"].iloc[i1] - fr["E_supply"].iloc[i0]
    assert E_raise >= (rig.supply.Ps - rig.supply.Pt) * Vs_min


def test_problem_integrator_matches_engine(gentle_run, gentle_schedule):
    """The problem's fixed-step RK4 (its substeps per 1 ms period) follows the engine's
    adaptive one on an open-loop run that opens every valve, within the margin the path
    constraint keeps for that difference (cheap: no optimisation)."""
    plant = make_plant("programmable")
    interval = FloorSettings().interval
    n_per = int(round(interval / 1e-3))
    F = interval_function(plant, gentle_run.pp, 1e-3, n_per, FloorSettings().substeps)
    core = list(core_states(plant))
    x, qs = gentle_run.x0[core], []
    for k in range(len(gentle_run.frame) // n_per):
        u = gentle_schedule.sample(np.array([k * interval + 1e-4]))[:, 0]
        x, q = F(x, u)
        qs.append(np.asarray(q).ravel())
    q = np.concatenate(qs)[:-1]  # the ends of periods 1..n-1: the frame's rows 1..n-1
    q_engine = gentle_run.frame["q"].to_numpy()[1:len(q) + 1]
    assert np.max(np.abs(q - q_engine)) <= FloorSettings().margin
    i_E = core.index(plant.state_names.index("E_supply"))
    E_engine = gentle_run.frame["E_supply"].iloc[-1]
    assert abs(float(x[i_E]) - E_engine) <= 0.01 * E_engine


def test_load_sensing_supply_is_refused(rig):
    sc = Scenario(model=rig, trajectory=MOVE, payload=PAYLOAD, supply="load-sensing")
    with pytest.raises(InputError, match="constant supply"):
        solve_floor(sc, SETTINGS)



def test_floor_json_records_the_model_file(floor, rig, tmp_path):
    """floor.json names its model file and its sha256, so that a report can leave out a
    floor of another plant (pvtool.report.floorfile.shown_floors)."""
    import hashlib

    from pvtool.commands.floor import floor_document

    model = tmp_path / "model.toml"
    model.write_text("# the model file's bytes\n")
    doc = floor_document(Scenario(model=rig, trajectory=MOVE, payload=PAYLOAD), floor,
                         SETTINGS, model)
    assert doc["model"] == str(model)
    assert doc["model_sha256"] == hashlib.sha256(model.read_bytes()).hexdigest()

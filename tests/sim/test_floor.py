"""The energy floor (issue 11, part 4) on a short move: its schedule, re-simulated open
loop with the engine, tracks within the issue's 1 mrad and uses no more supply energy
than any of the matrix's controllers on the same move; and it is not below the work the
lift needs (an independent bound: an energy balance, not the optimiser)."""

from __future__ import annotations

import pytest

from pvtool.control import registry
from pvtool.control.trajectory import TrajectorySpec
from pvtool.errors import InputError
from pvtool.model.arm import potential_energy
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position
from pvtool.sim.floor import FloorSettings, solve_floor
from pvtool.sim.metrics import run_metrics
from pvtool.sim.scenario import Scenario, run_scenario

#: A short raise, hold and lowering (0.04 rad at up to 0.3 rad/s, 1.2 s), 25 kg.
MOVE = TrajectorySpec(name="short", q0=-0.2, dq=0.04, vmax=0.3, amax=1.5, jmax=20.0,
                      t_up=0.1, t_down=0.6, t_end=1.2)
PAYLOAD = 25.0
SETTINGS = FloorSettings(max_iter=100, starts=("regeneration",), jit=False)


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
    assert len(controller_energy) == 4
    for name, E in controller_energy.items():
        assert floor.E_resim <= E, name


def test_floor_at_least_the_lift_work(floor, rig):
    """Supply energy of the raise >= potential energy gained minus the compression
    energy both chambers can give back from at most Ps (the balance E_supply = W_mech +
    E_thr + E_compw with E_thr >= 0 and W_mech >= dE_pot at rest)."""
    raise_ = next(ph for ph in floor.phases if ph.phase == "raise")
    dE_pot = (potential_energy(MOVE.q0 + MOVE.dq, rig.arm, PAYLOAD)
              - potential_energy(MOVE.q0, rig.arm, PAYLOAD))
    V1, V2 = chamber_volumes(cylinder_position(MOVE.q0 + MOVE.dq, rig.geometry),
                             rig.cylinder)
    stored = (V1 + V2) * rig.supply.Ps**2 / (2.0 * rig.fluid.beta)
    assert dE_pot > stored
    assert raise_.E_supply >= dE_pot - stored


def test_load_sensing_supply_is_refused(rig):
    sc = Scenario(model=rig, trajectory=MOVE, payload=PAYLOAD, supply="load-sensing")
    with pytest.raises(InputError, match="constant supply"):
        solve_floor(sc, SETTINGS)

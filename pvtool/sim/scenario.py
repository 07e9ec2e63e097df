"""Scenarios: a trajectory, a payload and a controller on a rig, ready to run."""

from __future__ import annotations

from dataclasses import dataclass

from pvtool.control import registry
from pvtool.control.base import Controller
from pvtool.control.trajectory import TrajectorySpec
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine, SimConfig, SimRun


@dataclass(frozen=True)
class Scenario:
    """One run: the controller's model ``model``, the simulated rig ``plant`` (defaults
    to the model), trajectory, payload (kg, unknown to the controller) and controller
    (a name of :mod:`pvtool.control.registry`)."""

    model: Rig
    trajectory: TrajectorySpec
    payload: float = 0.0
    controller: str = "offside"
    plant: Rig | None = None

    @property
    def label(self) -> str:
        """``{trajectory}_{payload}kg_{controller}``, used for file names."""
        return f"{self.trajectory.name}_{self.payload:g}kg_{self.controller}"


def build_controller(sc: Scenario) -> Controller:
    """The controller object of a scenario (``InputError`` for an unknown name)."""
    return registry.build_controller(sc.controller, sc.model, sc.trajectory)


def run_scenario(sc: Scenario, config: SimConfig | None = None) -> SimRun:
    """Simulate a scenario from rest at the trajectory's start (off-side at 200 kPa)."""
    ctrl = build_controller(sc)
    plant = make_plant(ctrl.plant_kind)
    pp = PlantParams(sc.plant or sc.model, mL=sc.payload)
    engine = Engine(plant, ctrl, pp, config or SimConfig())
    x0 = plant.initial_state(sc.trajectory.q0, pp)
    return engine.run(x0, sc.trajectory.t_end, pp)

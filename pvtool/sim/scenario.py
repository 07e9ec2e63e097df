"""Scenarios: a trajectory, a payload (or payload schedule), a disturbance torque and a
controller on a rig, ready to run.

A scenario's key names the plant side (trajectory, payload, disturbance) and its label
adds the controller; both are file-name safe: ``slow_25kg``, ``slow_0kg@0s+25kg@4.8s`` (a
payload schedule), ``slow_0kg_T0Nm@0s+900Nm@3s`` (a disturbance torque; none when it is
zero throughout) or, for a named scenario, the name instead of the torque
(``slow_0kg_overrunning-load``), then ``_offside`` in the label (:func:`scenario_key`,
:func:`run_label`). Unnamed keys differ whenever the numbers do; a named scenario's name
must be unique where it is used (the matrix checks).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from pvtool.control import registry
from pvtool.control.base import Controller
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import TrajectorySpec
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine, SimConfig, SimRun
from pvtool.sim.schedule import PlantSchedule, Schedule


def as_schedule(value: float | Schedule, kind: str) -> Schedule:
    """``value`` as a :class:`Schedule` (a number is a constant of that ``kind``)."""
    if isinstance(value, Schedule):
        return value
    return Schedule.constant(float(value), kind)  # type: ignore[arg-type]


def has_disturbance(disturbance: Schedule) -> bool:
    """Whether a disturbance schedule is anything but zero throughout."""
    return any(v != 0.0 for v in disturbance.values)


def name_slug(name: str) -> str:
    """A scenario name in labels: lower case, runs of other characters than letters and
    digits as one ``-`` (``"overrunning load"`` -> ``overrunning-load``)."""
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def scenario_key(trajectory: str, payload: Schedule, disturbance: Schedule,
                 name: str = "") -> str:
    """``{trajectory}_{payload}``, then the scenario's name (:func:`name_slug`) when it
    has one, else ``_T{disturbance}`` when there is a disturbance: ``slow_25kg``,
    ``slow_0kg@0s+25kg@4.8s``, ``slow_0kg_T0Nm@0s+900Nm@3s``, ``slow_0kg_overrunning-load``.
    """
    key = f"{trajectory}_{payload.label('kg')}"
    if name_slug(name):
        key += f"_{name_slug(name)}"
    elif has_disturbance(disturbance):
        key += f"_T{disturbance.label('Nm')}"
    return key


def run_label(trajectory: str, payload: Schedule, disturbance: Schedule, controller: str,
              name: str = "") -> str:
    """``{scenario_key}_{controller}``: a run's label and file stem."""
    return f"{scenario_key(trajectory, payload, disturbance, name)}_{controller}"


@dataclass(frozen=True)
class Scenario:
    """One run: the controller's model ``model``, the simulated rig ``plant`` (defaults
    to the model), trajectory, payload (kg, or a ``step`` :class:`Schedule`), controller
    (a name of :mod:`pvtool.control.registry`), disturbance torque (N m, or a ``linear``
    :class:`Schedule`), ``name``, what the scenario shows in reports (e.g.
    ``"overrunning load"``; empty for the paper's) and the ARC ``settings`` (None: the
    defaults). The controller knows neither the payload nor the disturbance."""

    model: Rig
    trajectory: TrajectorySpec
    payload: float | Schedule = 0.0
    controller: str = "offside"
    plant: Rig | None = None
    disturbance: float | Schedule = 0.0
    name: str = ""
    settings: ControllerSettings | None = None

    @property
    def payload_schedule(self) -> Schedule:
        """The payload as a schedule (kg)."""
        return as_schedule(self.payload, "step")

    @property
    def disturbance_schedule(self) -> Schedule:
        """The disturbance torque as a schedule (N m)."""
        return as_schedule(self.disturbance, "linear")

    @property
    def plant_schedule(self) -> PlantSchedule:
        """Payload and disturbance as the engine's plant inputs."""
        return PlantSchedule(self.payload_schedule, self.disturbance_schedule)

    @property
    def key(self) -> str:
        """The plant side of the label (:func:`scenario_key`)."""
        return scenario_key(self.trajectory.name, self.payload_schedule,
                            self.disturbance_schedule, self.name)

    @property
    def label(self) -> str:
        """``{key}_{controller}``, used for file names (``slow_25kg_offside``)."""
        return f"{self.key}_{self.controller}"


def build_controller(sc: Scenario) -> Controller:
    """The controller object of a scenario (``InputError`` for an unknown name)."""
    return registry.build_controller(sc.controller, sc.model, sc.trajectory, sc.settings)


def run_scenario(sc: Scenario, config: SimConfig | None = None) -> SimRun:
    """Simulate a scenario from rest at the trajectory's start (the lower chamber at
    200 kPa, the other holding the load at t = 0), with its payload and disturbance
    schedules as plant inputs."""
    ctrl = build_controller(sc)
    plant = make_plant(ctrl.plant_kind)
    sched = sc.plant_schedule
    pp = PlantParams(sc.plant or sc.model, mL=sched.payload.initial,
                     T0=sched.disturbance.initial)
    engine = Engine(plant, ctrl, pp, config or SimConfig())
    x0 = plant.initial_state(sc.trajectory.q0, pp)
    return engine.run(x0, sc.trajectory.t_end, pp, schedule=sched)

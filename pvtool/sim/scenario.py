"""Scenarios: a trajectory, a payload (or payload schedule), a disturbance torque and a
controller on a rig, ready to run.

A scenario's key names the plant side (trajectory, payload, disturbance, supply) and its
label adds the controller; both are file-name safe: ``slow_25kg``, ``slow_0kg@0s+25kg@4.8s``
(a payload schedule), ``slow_0kg_T0Nm@0s+900Nm@3s`` (a disturbance torque; none when it
is zero throughout) or, for a named scenario, the name instead of the torque
(``slow_0kg_overrunning-load``), then ``_ls`` for a load-sensing pump (nothing for the
constant supply) and ``_offside`` in the label (:func:`scenario_key`, :func:`run_label`).
Unnamed keys differ whenever the numbers do; a named scenario's name must be unique where
it is used (the matrix checks).
"""

from __future__ import annotations

import re
from collections.abc import Collection
from dataclasses import dataclass, replace

from pvtool.control import registry
from pvtool.control.base import Controller
from pvtool.control.estimates import estimate_bounds
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import TrajectorySpec, check_angles
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.results import SimRun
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


#: Label part of each supply model (the constant supply, the paper's, has none).
SUPPLY_TAGS = {"constant": "", "load-sensing": "ls"}


def scenario_key(trajectory: str, payload: Schedule, disturbance: Schedule,
                 name: str = "", supply: str = "constant") -> str:
    """``{trajectory}_{payload}``, then the scenario's name (:func:`name_slug`) when it
    has one, else ``_T{disturbance}`` when there is a disturbance, then ``_ls`` for the
    load-sensing supply: ``slow_25kg``, ``slow_0kg@0s+25kg@4.8s``,
    ``slow_0kg_T0Nm@0s+900Nm@3s``, ``slow_0kg_overrunning-load``, ``fast_25kg_ls``.
    """
    key = f"{trajectory}_{payload.label('kg')}"
    if name_slug(name):
        key += f"_{name_slug(name)}"
    elif has_disturbance(disturbance):
        key += f"_T{disturbance.label('Nm')}"
    if SUPPLY_TAGS.get(supply):
        key += f"_{SUPPLY_TAGS[supply]}"
    return key


def run_label(trajectory: str, payload: Schedule, disturbance: Schedule, controller: str,
              name: str = "", supply: str = "constant") -> str:
    """``{scenario_key}_{controller}``: a run's label and file stem."""
    return f"{scenario_key(trajectory, payload, disturbance, name, supply)}_{controller}"


def with_supply(rig: Rig, supply: str) -> Rig:
    """``rig`` with the supply model ``supply`` (``constant`` or ``load-sensing``; "" for
    the rig's own)."""
    if not supply or supply == rig.supply.model:
        return rig
    return replace(rig, supply=replace(rig.supply, model=supply))


@dataclass(frozen=True)
class Scenario:
    """One run: the controller's model ``model``, the simulated rig ``plant`` (defaults
    to the model), trajectory, payload (kg, or a ``step`` :class:`Schedule`), controller
    (a name of :mod:`pvtool.control.registry`), disturbance torque (N m, or a ``linear``
    :class:`Schedule`), ``name``, what the scenario shows in reports (e.g.
    ``"overrunning load"``; empty for the paper's), the ARC ``settings`` (None: the
    defaults) and the ``supply`` model (``constant`` or ``load-sensing``; "" for the
    model rig's ``[supply] model``), which plant and controller both get. The controller
    knows neither the payload nor the disturbance."""

    model: Rig
    trajectory: TrajectorySpec
    payload: float | Schedule = 0.0
    controller: str = "offside"
    plant: Rig | None = None
    disturbance: float | Schedule = 0.0
    name: str = ""
    settings: ControllerSettings | None = None
    supply: str = ""

    def __post_init__(self) -> None:
        """Refuse a trajectory outside the model's or the plant's working range
        (:func:`~pvtool.control.trajectory.check_angles`)."""
        check_angles(self.trajectory, self.model)
        if self.plant is not None:
            check_angles(self.trajectory, self.plant)

    @property
    def supply_model(self) -> str:
        """The supply model this scenario runs with."""
        return self.supply or self.model.supply.model

    @property
    def model_rig(self) -> Rig:
        """The controller's model with the supply of :attr:`supply_model` (the registry
        applies the controller's valve variant when it builds the controller)."""
        return with_supply(self.model, self.supply_model)

    @property
    def plant_rig(self) -> Rig:
        """The simulated rig as this run uses it: the supply of :attr:`supply_model` and
        the controller's valve variant
        (:meth:`~pvtool.control.registry.ControllerSpec.rig_for`)."""
        return registry.get_spec(self.controller).rig_for(
            with_supply(self.plant or self.model, self.supply_model))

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
                            self.disturbance_schedule, self.name, self.supply_model)

    @property
    def label(self) -> str:
        """``{key}_{controller}``, used for file names (``slow_25kg_offside``)."""
        return f"{self.key}_{self.controller}"


def build_controller(sc: Scenario) -> Controller:
    """The controller object of a scenario (``InputError`` for an unknown name)."""
    return registry.build_controller(sc.controller, sc.model_rig, sc.trajectory, sc.settings)


def estimate_bounds_of(sc: Scenario) -> dict[str, tuple[float, float]]:
    """Projection bounds of the estimates the scenario's controller adapts and logs.

    Parameters
    ----------
    sc : Scenario
        The run; its controller's model (:attr:`Scenario.model_rig`) and settings give
        the bounds (:func:`pvtool.control.estimates.estimate_bounds`).

    Returns
    -------
    dict
        Frame column -> ``(low, high)`` in the estimate's unit: th1..th6 for an ARC
        controller, and thp1, thp2 (the active off-side regulator's [thb, thQ], both
        regulators in the same box) on the programmable valve; nothing for a controller
        without estimates. For :func:`pvtool.sim.metrics.run_metrics`' ``bounds``.
    """
    ctrl = build_controller(sc)
    if "th1" not in ctrl.log_names:
        return {}
    lo, hi, plo, phi = estimate_bounds(sc.model_rig, (sc.settings or ControllerSettings()).arc)
    out = {f"th{i}": (float(a), float(b)) for i, (a, b) in enumerate(zip(lo, hi, strict=True),
                                                                      start=1)}
    if ctrl.plant_kind == "programmable" and "thp1" in ctrl.log_names:
        out.update({f"thp{i}": (float(a), float(b))
                    for i, (a, b) in enumerate(zip(plo, phi, strict=True), start=1)})
    return out


def scenario_plant_params(sc: Scenario) -> PlantParams:
    """The plant parameters of a scenario: :attr:`Scenario.plant_rig` with its payload
    and disturbance torque at t = 0."""
    sched = sc.plant_schedule
    return PlantParams(sc.plant_rig, mL=sched.payload.initial, T0=sched.disturbance.initial)


def scenario_engine(sc: Scenario, config: SimConfig | None = None,
                    columns: Collection[str] | None = None,
                    plant_params: PlantParams | None = None) -> Engine:
    """The engine of a scenario: its controller (:func:`build_controller`), the plant that
    drives, its plant parameters (or ``plant_params``) as the template. It runs every
    scenario of the same model, trajectory, controller, settings and supply (its
    controller side); the plant side (plant rig, payload, disturbance) may differ."""
    ctrl = build_controller(sc)
    return Engine(make_plant(ctrl.plant_kind), ctrl, plant_params or scenario_plant_params(sc),
                  config or SimConfig(), columns)


def run_scenario(sc: Scenario, config: SimConfig | None = None, *,
                 columns: Collection[str] | None = None,
                 engine: Engine | None = None) -> SimRun:
    """Simulate a scenario from rest at the trajectory's start (the lower chamber at
    200 kPa, the other holding the load at t = 0), with its payload and disturbance
    schedules as plant inputs, on :attr:`Scenario.plant_rig`; the frame keeps only
    ``columns`` when given (the engine then logs no more: :class:`~pvtool.sim.engine.Engine`).
    ``engine``: a :func:`scenario_engine` of a scenario with the same controller side,
    reused (with its own config and columns; a sweep runs many plants on one)."""
    pp = scenario_plant_params(sc)
    if engine is None:
        engine = scenario_engine(sc, config, columns, pp)
    x0 = engine.plant.initial_state(sc.trajectory.q0, pp)
    return engine.run(x0, sc.trajectory.t_end, pp, schedule=sc.plant_schedule)

"""The one list of controllers selectable by name.

Each entry (:class:`ControllerSpec`) says how to build the controller from the
controller's model of the rig and the desired trajectory, which plant it drives, how the
report names and colours it, and whether it belongs to the paper's scenario matrix. The
CLI choices, the matrix (:mod:`pvtool.sim.matrix`), the scenarios
(:mod:`pvtool.sim.scenario`) and the report style (:mod:`pvtool.report.style`) read it;
a new controller variant is one more entry here.

=========================  ============  ==============================================
name                       plant         controller
=========================  ============  ==============================================
``offside``                programmable  ARC with the measured off-side pressure (paper)
``offside-regen``          programmable  the same with the regenerative raise T6 added
                                         to the paper's mode table
``constp0``                programmable  ARC with the off-side pressure taken as P0
``conventional``           conventional  ARC on a symmetric four-way valve
``conventional-matched``   conventional  the same ARC on a four-way valve whose B-port
                                         orifices are matched to the cylinder's area
                                         ratio (:func:`matched_ports`)
``position``               programmable  proportional position control (baseline)
``position-conventional``  conventional  the same on the four-way valve
=========================  ============  ==============================================

Colours are the Okabe-Ito colour-blind-safe palette (grey for the conventional valves,
black for ``offside-regen``, a darker reddish purple for ``position-conventional``); the
report shows the matrix controllers (:func:`matrix_controllers`).

An entry may change the rig it runs on (``rig_variant``, applied to the controller's
model and to the simulated plant alike): the matched four-way valve is the rig's
``[conventional]`` valve with ``port_ratio = A2/A1``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

from pvtool.control.base import Controller
from pvtool.control.settings import ControllerSettings
from pvtool.control.simple import PositionController, PositionGains
from pvtool.control.trajectory import TrajectorySpec
from pvtool.control.variants import (
    CONSTANT_P0,
    MEASURED_OFFSIDE,
    REGEN_OFFSIDE,
    ConventionalArcController,
    ProgrammableArcController,
)
from pvtool.errors import InputError
from pvtool.model.params import Rig

__all__ = [
    "REGISTRY",
    "ControllerSpec",
    "build_controller",
    "controller_names",
    "get_spec",
    "matrix_controllers",
]


@dataclass(frozen=True)
class ControllerSpec:
    """A controller selectable by name.

    Parameters
    ----------
    name : str
        Name used on the command line, in file names and in metrics.json.
    label : str
        Human name used in reports.
    color, tint : str
        Its colour in every figure and a lighter tint for a second quantity of a panel
        (hex RGB).
    plant_kind : str
        Plant the commands are meant for: ``programmable`` or ``conventional``.
    factory : callable
        ``factory(model, trajectory, settings) -> Controller``: the controller for the
        controller's model of the rig (:class:`~pvtool.model.params.Rig`), the desired
        motion (:class:`~pvtool.control.trajectory.TrajectorySpec`) and the ARC settings
        (:class:`~pvtool.control.settings.ControllerSettings`; the simple controllers
        have their own fixed gains and ignore it).
    in_matrix : bool
        Whether the paper's scenario matrix runs it.
    rig_variant : callable or None
        ``rig_variant(rig) -> Rig``: the valve this entry runs on, made from the rig file's
        (None: the rig as it is).
    """

    name: str
    label: str
    color: str
    tint: str
    plant_kind: str
    factory: Callable[[Rig, TrajectorySpec, ControllerSettings], Controller]
    in_matrix: bool
    rig_variant: Callable[[Rig], Rig] | None = None

    def rig_for(self, rig: Rig) -> Rig:
        """The rig this controller runs on (:attr:`rig_variant` applied to ``rig``)."""
        return rig if self.rig_variant is None else self.rig_variant(rig)


def matched_ports(rig: Rig) -> Rig:
    """``rig`` with its four-way valve's B-port orifices (P->B, B->T) at A2/A1 of the
    A-port ones: meter-in to meter-out gain in the cylinder's area ratio, the usual
    choice for a single-rod cylinder (docs/energy.md, "Baselines"). With it, the extending
    cylinder's Ps - P1 equals P2 - Pt, and the retracting one's P1 - Pt equals Ps - P2,
    instead of the pressure intensification of a symmetric spool. The A-port table (and
    so the head-side flow and the speed it allows) is the rig's."""
    c = rig.cylinder
    return replace(rig, conventional=replace(rig.conventional, port_ratio=c.A2 / c.A1))


def _offside(model: Rig, trajectory: TrajectorySpec, settings: ControllerSettings
             ) -> Controller:
    return ProgrammableArcController(model, trajectory, settings, policy=MEASURED_OFFSIDE)


def _offside_regen(model: Rig, trajectory: TrajectorySpec, settings: ControllerSettings
                   ) -> Controller:
    return ProgrammableArcController(model, trajectory, settings, policy=REGEN_OFFSIDE)


def _constp0(model: Rig, trajectory: TrajectorySpec, settings: ControllerSettings
             ) -> Controller:
    return ProgrammableArcController(model, trajectory, settings, policy=CONSTANT_P0)


def _conventional(model: Rig, trajectory: TrajectorySpec, settings: ControllerSettings
                  ) -> Controller:
    return ConventionalArcController(model, trajectory, settings)


def _position(model: Rig, trajectory: TrajectorySpec, settings: ControllerSettings
              ) -> Controller:
    """Deadband compensation with the deadband of v2 (the meter-in valve of a raise)."""
    gains = PositionGains(deadband=model.valves[1].deadband)
    return PositionController(trajectory, gains, "programmable")


def _position_conventional(model: Rig, trajectory: TrajectorySpec, settings: ControllerSettings
                           ) -> Controller:
    gains = PositionGains(deadband=model.conventional.deadband)
    return PositionController(trajectory, gains, "conventional")


_SPECS = (
    ControllerSpec("offside", "off-side ARC", "#0072B2", "#56B4E9", "programmable",
                   _offside, True),
    ControllerSpec("offside-regen", "off-side ARC, regenerative raise", "#000000",
                   "#8C8C8C", "programmable", _offside_regen, True),
    ControllerSpec("constp0", "constant-P0 ARC", "#D55E00", "#E69F00", "programmable",
                   _constp0, True),
    ControllerSpec("conventional", "conventional valve", "#6E6E6E", "#A8A8A8",
                   "conventional", _conventional, True),
    ControllerSpec("conventional-matched", "conventional valve, matched ports", "#009E73",
                   "#7FCEB9", "conventional", _conventional, True, matched_ports),
    ControllerSpec("position", "position control", "#CC79A7", "#E5B8D3", "programmable",
                   _position, False),
    ControllerSpec("position-conventional", "position control, conventional valve",
                   "#8E5578", "#C7A3BA", "conventional", _position_conventional, False),
)

#: Every controller by name, in this order: offside, offside-regen, constp0, conventional,
#: conventional-matched, position, position-conventional.
REGISTRY: Mapping[str, ControllerSpec] = MappingProxyType({s.name: s for s in _SPECS})


def controller_names() -> tuple[str, ...]:
    """Names of every controller, in registry order."""
    return tuple(REGISTRY)


def matrix_controllers() -> tuple[str, ...]:
    """Names of the controllers of the paper's scenario matrix, in report order."""
    return tuple(name for name, spec in REGISTRY.items() if spec.in_matrix)


def get_spec(name: str) -> ControllerSpec:
    """The registry entry of ``name``.

    Raises
    ------
    InputError
        ``name`` is not a registered controller (the message lists the names).
    """
    try:
        return REGISTRY[name]
    except KeyError:
        raise InputError(f"unknown controller {name!r}; choose one of "
                         f"{', '.join(REGISTRY)}") from None


def build_controller(name: str, model: Rig, trajectory: TrajectorySpec,
                     settings: ControllerSettings | None = None) -> Controller:
    """The controller ``name`` for the controller's model ``model`` (with the entry's
    ``rig_variant``), the desired motion ``trajectory`` and the ARC ``settings`` (default:
    :class:`ControllerSettings()`).

    Raises
    ------
    InputError
        Unknown ``name`` (see :func:`get_spec`).
    """
    spec = get_spec(name)
    return spec.factory(spec.rig_for(model), trajectory, settings or ControllerSettings())

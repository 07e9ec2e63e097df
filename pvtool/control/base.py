"""What the simulation engine needs from a controller.

A controller is evaluated once per control period (zero-order hold on its commands). It
is written as a CasADi expression builder, so one definition serves the compiled engine
and the scipy reference (which calls the same CasADi function per period):

    (t, y, c, w, P) -> (u, c_next, log)

* ``t`` time (s); ``y`` measurements ``[q, qd, P1, P2, Ps]`` (rad, rad/s, Pa, Pa, Pa;
  Ps the measured supply pressure, the pump's);
* ``c`` controller state (e.g. parameter estimates, current mode);
* ``w`` exogenous per-period inputs (reference trajectory samples, scheduled commands),
  computed in numpy before the run by :meth:`Controller.exogenous`;
* ``P`` the controller's numeric parameters as a (symbolic) frozen dataclass, so that a
  new gain or model does not change the generated code;
* ``u`` the plant's commands (:attr:`~pvtool.model.plant.Plant.command_names`): the valve
  commands (V), then the pump pressure command ``P_cmd`` (Pa; 0 for a controller that
  does not command the pump); ``log`` the signals written to the result frame, a mapping
  name -> expression with exactly the names of :attr:`Controller.log_names`; the engine
  writes them in the order of ``log_names`` (:func:`ordered_log`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np


class Controller(ABC):
    """Base class of controllers run by :mod:`pvtool.sim.engine`."""

    #: Short name used in file names and reports.
    name: str = "controller"
    #: Plant kind the commands are meant for: ``programmable`` or ``conventional``.
    plant_kind: str = "programmable"
    #: Names of the controller state entries.
    state_names: tuple[str, ...] = ()
    #: Names of the logged signals, in the order of the result frame's columns.
    log_names: tuple[str, ...] = ()
    #: Names of the per-period exogenous inputs.
    exo_names: tuple[str, ...] = ()

    @property
    @abstractmethod
    def params(self) -> Any:
        """Frozen dataclass of the controller's numeric parameters."""

    @abstractmethod
    def step(self, t: Any, y: Any, c: Any, w: Any,
             P: Any) -> tuple[list[Any], list[Any], Mapping[str, Any]]:
        """One control period: ``(u, c_next, log)``, commands and next state as lists of
        expressions, ``log`` as a mapping name -> expression (see module docstring)."""

    @abstractmethod
    def exogenous(self, t: np.ndarray) -> np.ndarray:
        """Exogenous inputs for the periods starting at ``t`` (s): ``(len(exo_names), N)``."""

    def prepare(self, P: Any) -> Any:
        """Parameters as :meth:`step` uses them, computed once per run outside the time
        loop (e.g. valve tables as segments); numbers or symbols. Default: ``P``."""
        return P

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        """Controller state at the start, from the first measurement ``y0``."""
        return np.zeros(len(self.state_names))

    def structure_key(self) -> str:
        """Text that changes whenever the generated code would (not the numbers)."""
        return f"{type(self).__module__}.{type(self).__qualname__}"


def ordered_log(controller: Controller, log: Mapping[str, Any]) -> list[Any]:
    """The logged expressions of one :meth:`Controller.step` in the order of
    ``controller.log_names``.

    Raises
    ------
    ValueError
        ``log`` does not have exactly the names of ``log_names`` (a programming error of
        the controller).
    """
    names = controller.log_names
    if set(log) != set(names) or len(log) != len(names):
        missing = [k for k in names if k not in log]
        extra = [k for k in log if k not in names]
        raise ValueError(f"controller {controller.name!r} logs do not match its log_names "
                         f"(missing {missing}, not declared {extra})")
    return [log[k] for k in names]

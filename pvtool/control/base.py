"""What the simulation engine needs from a controller.

A controller is evaluated once per control period (zero-order hold on its commands). It
is written as a CasADi expression builder, so one definition serves the compiled engine
and the scipy reference (which calls the same CasADi function per period):

    (t, y, c, w, P) -> (u, c_next, log)

* ``t`` time (s); ``y`` measurements ``[q, qd, P1, P2]`` (rad, rad/s, Pa, Pa);
* ``c`` controller state (e.g. parameter estimates, current mode);
* ``w`` exogenous per-period inputs (reference trajectory samples, scheduled commands),
  computed in numpy before the run by :meth:`Controller.exogenous`;
* ``P`` the controller's numeric parameters as a (symbolic) frozen dataclass, so that a
  new gain or model does not change the generated code;
* ``u`` valve commands (V); ``log`` signals written to the result frame.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

MEASUREMENTS = ("q", "qd", "P1", "P2")


class Controller(ABC):
    """Base class of controllers run by :mod:`pvtool.sim.engine`."""

    #: Short name used in file names and reports.
    name: str = "controller"
    #: Plant kind the commands are meant for: ``programmable`` or ``conventional``.
    plant_kind: str = "programmable"
    #: Names of the controller state entries.
    state_names: tuple[str, ...] = ()
    #: Names of the logged signals.
    log_names: tuple[str, ...] = ()
    #: Names of the per-period exogenous inputs.
    exo_names: tuple[str, ...] = ()

    @property
    @abstractmethod
    def params(self) -> Any:
        """Frozen dataclass of the controller's numeric parameters."""

    @abstractmethod
    def step(self, t: Any, y: Any, c: Any, w: Any, P: Any) -> tuple[list, list, list]:
        """One control period: returns ``(u, c_next, log)`` as lists of expressions."""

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

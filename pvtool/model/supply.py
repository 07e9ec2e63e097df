"""The supply's pump pressure: a constant supply at Ps or a load-sensing pump with
first-order dynamics, a pressure command and a flow limit (docs/energy.md, "Supply
models"). The plant (:mod:`pvtool.model.plant`) makes the pump pressure ``Pp`` a state
and integrates :func:`pump_pressure_rate`; the functions accept floats, numpy arrays or
CasADi symbols."""

from __future__ import annotations

from typing import Any

from pvtool.model import ops
from pvtool.model.params import Supply


def pump_reference(P_fed: Any, supply: Supply, P_cmd: Any = 0.0) -> Any:
    """Pressure (Pa) a load-sensing pump settles at: the controller's pressure command
    ``P_cmd`` or the load-sense pressure ``P_fed`` (highest pressure of the chambers fed
    now, Pt when none is) plus the margin, whichever is higher, at least the standby
    pressure and at most the relief setting (docs/energy.md, "Supply models"):
    ``P_ref = min(max(P_cmd, P_fed + margin, P_standby), P_max)``. The hydraulic load
    sense is the command's lower limit, as on an electro-hydraulic load-sensing pump;
    ``P_cmd = 0`` is the purely hydraulic pump."""
    low = ops.fmax(ops.fmax(P_cmd, P_fed + supply.margin), supply.P_standby)
    return ops.fmin(low, supply.P_max)


def pump_pressure_rate(Pp: Any, P_fed: Any, supply: Supply, ls: Any, P_cmd: Any = 0.0,
                       Qs: Any = 0.0, beta: Any = 1.0) -> Any:
    """dPp/dt (Pa/s) of the pump pressure ``Pp`` (Pa).

    Load-sensing pump (``ls = 1``): the pressure follows :func:`pump_reference` with the
    lag ``tau_p`` while the pump can deliver what the valves draw, and falls at the rate
    the pump line's compliance gives once they draw more than its flow limit:

        dPp/dt = min((P_ref - Pp) / tau_p, beta / V_line (Q_max - Qs))

    (the pump's displacement controller asks for the flow ``Qs + V_line/beta (P_ref -
    Pp)/tau_p``, the swash plate gives at most ``Q_max``, and the line's volume takes the
    difference). ``Qs`` (m^3/s) the supply valves' flow, ``beta`` (Pa) the oil's bulk
    modulus. Constant supply (``ls = 0``): 0, Pp stays at Ps.
    """
    lag = (pump_reference(P_fed, supply, P_cmd) - Pp) / supply.tau_p
    return ls * ops.fmin(lag, beta / supply.V_line * (supply.Q_max - Qs))

"""The supply's pump pressure: a constant supply at Ps or a load-sensing pump with
first-order dynamics (docs/energy.md, "Supply models"). The plant
(:mod:`pvtool.model.plant`) makes the pump pressure ``Pp`` a state and integrates
:func:`pump_pressure_rate`; the functions accept floats, numpy arrays or CasADi symbols."""

from __future__ import annotations

from typing import Any

from pvtool.model import ops
from pvtool.model.params import Supply


def pump_reference(P_fed: Any, supply: Supply) -> Any:
    """Pressure (Pa) a load-sensing pump settles at: the load-sense pressure ``P_fed``
    (highest pressure of the chambers fed now, Pt when none is) plus the margin, at least
    the standby pressure and at most the relief setting (docs/energy.md, "Supply models")."""
    return ops.fmax(ops.fmin(P_fed + supply.margin, supply.P_max), supply.P_standby)


def pump_pressure_rate(Pp: Any, P_fed: Any, supply: Supply, ls: Any) -> Any:
    """dPp/dt (Pa/s) of the pump pressure ``Pp``: ``(P_ref - Pp) / tau_p`` for the
    load-sensing pump (``ls = 1``, :func:`pump_reference`), 0 for the constant supply
    (``ls = 0``, Pp stays at Ps)."""
    return ls * (pump_reference(P_fed, supply) - Pp) / supply.tau_p

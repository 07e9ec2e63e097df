"""The regenerative raise T6: the head pressure it needs, whether the supply can give it,
the supply power it costs against T1, its off-side regulator and the drained rod chamber
regulation waits for after it (docs/control.md, "Regenerative raise").

In T6 the rod chamber's oil crosses to the head through v3 (v1, v4, v5 shut) and the
supply tops up the difference, so both chambers are near the head pressure: with the rod
chamber held ``dP3`` above the head (the cross port's set drop),

    F = P1 A1 - (P1 + dP3) A2   =>   P1_T6 = (F + dP3 A2) / (A1 - A2)

against T1's ``P1_T1 = (F + P0 A2) / A1`` (rod chamber at P0). The supply flows are
``Qs_T6 = (A1 - A2) x'`` and ``Qs_T1 = A1 x'``, so the expected supply powers are

    W_T1 = Pp_T1 A1 x',   W_T6 = Pp_T6 (A1 - A2) x'

with ``Pp = Ps`` on a constant supply and ``Pp = P1 + margin`` on a load-sensing pump.
On a constant supply T6 always costs less; on the pump it does whenever
``dP3 < P0 + margin``. T6 is feasible while its head pressure stays ``reserve`` below
the highest supply pressure (Ps measured, or the pump's relief P_max): v2 needs a drop to
meter, and the force loop a margin beyond the model's load. The reserve is at least
the drop v2 needs fully open for ``Qs_T6``. The way in is ``band`` below the limit, the
way out at it (hysteresis on the load).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.control.arc import Measured
from pvtool.control.arc_period import ArcPeriod
from pvtool.control.regulator import (
    RegulatorGains,
    RegulatorInput,
    RegulatorOutput,
    offside_p2,
)
from pvtool.control.settings import ArcParams, ControllerSettings
from pvtool.model import ops
from pvtool.model.params import Rig
from pvtool.model.valves import full_open_gain


@dataclass(frozen=True)
class RaiseChoice:
    """Whether T6 may be entered (``enter``) or kept (``stay``) instead of T1 (bool
    expressions), and the head pressures (Pa) each mode needs for the load."""

    enter: Any
    stay: Any
    P1_T1: Any
    P1_T6: Any


def head_pressures(F: Any, P0: Any, dP3: Any, model: Rig) -> tuple[Any, Any]:
    """Head pressure (Pa) that holds the load force ``F`` (N) in T1 (rod chamber at the
    set pressure ``P0``) and in T6 (rod chamber ``dP3`` above the head); module
    docstring."""
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    return (F + P0 * A2) / A1, (F + dP3 * A2) / (A1 - A2)


def supply_powers(P1_T1: Any, P1_T6: Any, x_vel: Any, Ps: Any, margin: Any, ls: Any,
                  model: Rig) -> tuple[Any, Any]:
    """Expected supply power (W) of T1 and T6 at the cylinder speed ``x_vel`` (m/s):
    ``Pp A x'`` with ``Pp`` the constant ``Ps`` (``ls = 0``) or the head pressure plus
    the pump's ``margin`` (``ls = 1``); module docstring."""
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    v = ops.fabs(x_vel)
    Pp1 = (1.0 - ls) * Ps + ls * (P1_T1 + margin)
    Pp6 = (1.0 - ls) * Ps + ls * (P1_T6 + margin)
    return Pp1 * A1 * v, Pp6 * (A1 - A2) * v


def raise_choice(F: Any, x_vel: Any, Ps: Any, ls: Any, model: Rig,
                 settings: ControllerSettings) -> RaiseChoice:
    """T6 against T1 for a raise with load force ``F`` (N, the adaptive part of the
    desired load force) at the desired cylinder speed ``x_vel`` (m/s).

    Parameters
    ----------
    Ps : measured supply pressure (Pa); the limit on a load-sensing pump (``ls = 1``) is
        its relief ``model.supply.P_max``
    settings : the rod chamber's set pressure in T1 (``regulator.P0``, Pa), the cross
        port's set drop in T6 (``regulator.dP_regen``, Pa), the least drop kept between
        T6's head pressure and the supply limit and the hysteresis band below it for
        entering T6 (``modes.regen_reserve``, ``modes.regen_band``, Pa)

    Returns
    -------
    RaiseChoice
        ``enter`` and ``stay``: T6 is feasible and costs less supply power than T1.
    """
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    sup, reg, th = model.supply, settings.regulator, settings.modes
    P_top = (1.0 - ls) * Ps + ls * sup.P_max
    Qs6 = (A1 - A2) * ops.fabs(x_vel)
    dP_meter = (Qs6 / full_open_gain(model.valves[1])) ** 2
    limit = P_top - ops.fmax(th.regen_reserve, dP_meter)
    P1_T1, P1_T6 = head_pressures(F, reg.P0, reg.dP_regen, model)
    W1, W6 = supply_powers(P1_T1, P1_T6, x_vel, Ps, sup.margin, ls, model)
    cheaper = W6 < W1
    enter = ops.if_else(cheaper, ops.if_else(P1_T6 <= limit - th.regen_band, 1.0, 0.0), 0.0)
    stay = ops.if_else(cheaper, ops.if_else(P1_T6 <= limit, 1.0, 0.0), 0.0)
    return RaiseChoice(enter > 0.5, stay > 0.5, P1_T1, P1_T6)


def regen_conditions(k: ArcPeriod, P: ArcParams) -> tuple[Any, Any]:
    """Whether T6 may be entered and kept this period (:func:`raise_choice` with the
    adaptive desired load force P_Lda, Eq. (16), and, where it grows, the desired jerk's
    part a look-ahead later through dP_Ld/dqdd_d: T6 is not entered at the start of an
    acceleration it could not carry to its end)."""
    st = P.settings
    F = k.s1.P_Lda + ops.fmax(k.grad[4] * st.modes.regen_lookahead * k.d.qddd_d, 0.0)
    ch = raise_choice(F, k.xd_vel, P.model.supply.Ps, P.ls, P.model, st)
    return ch.enter, ch.stay


def regen_regulator(k: ArcPeriod, thp: list[Any], P: ArcParams) -> RegulatorOutput:
    """T6's off-side regulator: the P2 regulator, Eqs. (8)-(12), with the set pressure
    P1 + dP_regen (the rod chamber held just above the head)."""
    reg, m = P.settings.regulator, k.m
    return offside_p2(RegulatorInput(m.P2, k.V2, P.model.cylinder.A2, m.qd, k.xp, thp),
                      RegulatorGains(reg.kp, k.lo[3], m.P1 + reg.dP_regen))


def rod_drained(m: Measured, P: ArcParams) -> Any:
    """Whether the rod chamber is back near P0 (within the regulator's ``ki_band``),
    which R3 waits for with the regenerative raise: after T6 the rod chamber is at the
    head pressure, and shut in R3 it stayed there until the lowering's start, which
    then drained it at once and lost the boom by 3-4 mrad."""
    reg = P.settings.regulator
    return ops.fabs(m.P2 - reg.P0) < reg.ki_band

"""Inverse map of the four-way valve (docs/control.md, "Controllers"): one spool command
for the ARC's net flow demand, through the conventional valve's linked orifices and the
drops of :func:`pvtool.control.inverse_map.planned_drops`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.control.inverse_map import Q_TOL, RS_MIN, planned_drops
from pvtool.model import ops
from pvtool.model.params import Rig
from pvtool.model.valves import full_open_gain, inverse_flow_gain, reg_sqrt


@dataclass(frozen=True)
class SpoolCommand:
    """Conventional valve: spool command ``u`` (V, > 0 extends), the linked model flows
    ``Q1`` into the head and ``Q2`` out of the rod chamber (m^3/s), ``extend`` (bool
    expression) and ``clip`` (0 or 1)."""

    u: Any
    Q1: Any
    Q2: Any
    extend: Any
    clip: Any


def conventional_command(N: Any, c1: Any, c2: Any, P1: Any, P2: Any, model: Rig,
                         ls: Any = 0.0) -> SpoolCommand:
    """Spool command of the four-way valve for the net flow demand ``N = c1 Q1 + c2 Q2``.

    With linked orifices ``Q1 = K rs1``, ``Q2 = K r rs2`` (extend: rs1 = reg_sqrt(Ps - P1),
    rs2 = reg_sqrt(P2 - Pt); retract: Q1 = -K reg_sqrt(P1 - Pt), Q2 = -K r reg_sqrt(Ps -
    P2); r the valve's B-port ``port_ratio``, the drops of :func:`planned_drops`), so
    ``K = |N| / (c1 rs1 + c2 r rs2)``: the head-side flow that the ARC asks for,
    ``Q1M = K rs1``, with the rod-side flow it brings along. The direction is the sign of
    ``N``; ``K`` is clipped to [0, K_full] and inverted through the conventional table.

    Parameters
    ----------
    N : net flow demand (m^2/s); c1 = A1/V1, c2 = A2/V2 (1/m); P1, P2 measured (Pa)
    ls : 1 for a load-sensing pump, 0 for a constant supply
    """
    cv, dPt = model.conventional, model.dPt
    d = planned_drops(P1, P2, model.supply, ls)
    r = cv.port_ratio
    rs1p, rs2p = reg_sqrt(d[1], dPt), r * reg_sqrt(d[4], dPt)
    rs1n, rs2n = reg_sqrt(d[0], dPt), r * reg_sqrt(d[3], dPt)
    extend = N > 0
    g = ops.if_else(extend, c1 * rs1p + c2 * rs2p, c1 * rs1n + c2 * rs2n)
    g_min = RS_MIN * (c1 + c2)
    ok = g > g_min
    K_raw = ops.fabs(N) / ops.fmax(g, g_min)
    K_full = full_open_gain(cv)
    K = ops.if_else(ok, ops.clip(K_raw, 0.0, K_full), 0.0 * K_raw)
    mag = ops.fmin(inverse_flow_gain(K, cv), cv.v_max)
    u = ops.if_else(extend, mag, -mag)
    Q1 = ops.if_else(extend, K * rs1p, -K * rs1n)
    Q2 = ops.if_else(extend, K * rs2p, -K * rs2n)
    wanted = ops.if_else(ops.fabs(N) > Q_TOL * (c1 + c2), 1.0, 0.0)
    clip = ops.if_else(ok, ops.if_else(K_raw > K_full, 1.0, 0.0), wanted) + 0.0 * N
    return SpoolCommand(u, Q1, Q2, extend, clip)

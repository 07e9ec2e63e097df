"""The valve openings of a plant as the engine's step choice sees them: each opening's
state, its held command and the metering edges it drives, with how strongly a change of
each edge's flow gain moves a chamber pressure.

The flow gain of an edge, ``K(s x - deadband)`` (:func:`~pvtool.model.valves.flow_gain`),
is piecewise linear in the opening: its slope jumps at the deadband and at every knot of
the table. Where the opening crosses such a point within a control period, the chamber
pressure rates have a kink in time, which an RK4 step across it integrates only to first
order (:mod:`pvtool.sim.stepchoice`). A supply path crossing its deadband also switches
the load-sense pressure that a load-sensing pump follows: the pump pressure rate jumps.
The opening itself follows the linear dynamics of Eq. (6) towards the held command, so
where it crosses is known before the period is integrated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.model import ops
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position
from pvtool.model.valves import B_PORT, SPOOL_EDGES, PreparedValve, reg_sqrt, valve_pressure_drops


@dataclass(frozen=True)
class Edge:
    """A metering edge driven by an opening ``x``: its own opening is ``sign * x`` (V)
    through the table of ``valve``; ``rate`` (Pa/s per m^3/s/sqrt(Pa)) is how fast a unit
    of its flow gain moves the chamber pressure it feeds most, beta/V |reg_sqrt(dP)|
    (times the port ratio of a four-way valve's B-port path). A supply path is the
    load-sense path ``fed`` (0 head, 1 rod chamber; -1 for the other edges): opening or
    closing it changes the pump pressure rate by up to ``jump`` (Pa/s)."""

    sign: float
    valve: PreparedValve
    rate: Any
    fed: int = -1
    jump: Any = 0.0


@dataclass(frozen=True)
class Opening:
    """A valve opening of the state vector: its index ``i_x`` (V) and that of its rate
    ``i_xd`` (V/s), the held ``command`` (V, clipped) and the ``edges`` it drives."""

    i_x: int
    i_xd: int
    command: Any
    edges: tuple[Edge, ...]


def fed_path(state_open: Any, fed: Any, i: int) -> Any:
    """Whether the load sense counts supply path ``i`` (0 head, 1 rod chamber) as open:
    ``state_open`` (from the opening) unless ``fed[i]`` says (1 open, 0 closed; a
    negative entry, or ``fed`` None: from the opening). The engine fixes the paths an
    opening switches at a split period's crossing, so that each side of it sees its own
    (:mod:`pvtool.sim.substeps`)."""
    if fed is None:
        return state_open
    return ops.if_else(fed[i] < 0, state_open, fed[i] > 0.5)


def _jumps(x: Any, p: Any) -> tuple[Any, Any]:
    """Upper bounds (Pa/s) of the change of the pump pressure rate when the head or the
    rod chamber's supply path opens or closes: ls |P_i - Pt| / tau_p."""
    sp = p.rig.supply
    return tuple(p.ls * ops.fabs(P - sp.Pt) / sp.tau_p for P in (x[2], x[3]))


def _edge_rates(x: Any, Pp: Any, p: Any) -> list[Any]:
    """beta/V |reg_sqrt(dP)| (Pa/s per m^3/s/sqrt(Pa)) of the paths v1..v5 at the
    chamber pressures of the state ``x`` and the pump pressure ``Pp`` (Pa); the
    cross-port v3 feeds both chambers: the larger."""
    rig = p.rig
    V1, V2 = chamber_volumes(cylinder_position(x[0], rig.geometry), rig.cylinder)
    g1, g2 = rig.fluid.beta / V1, rig.fluid.beta / V2
    feeds = (g1, g1, ops.fmax(g1, g2), g2, g2)
    dps = valve_pressure_drops(x[2], x[3], Pp, rig.supply.Pt)
    return [g * ops.fabs(reg_sqrt(dp, rig.dPt)) for g, dp in zip(feeds, dps, strict=True)]


def cartridge_openings(x: Any, Pp: Any, commands: list[Any], p: Any) -> tuple[Opening, ...]:
    """The five cartridge openings x1..x5 (states 4..8, rates 9..13) with their clipped
    ``commands`` (V), one edge each; ``Pp`` the pump pressure (Pa)."""
    rates, jumps = _edge_rates(x, Pp, p), _jumps(x, p)
    fed = {1: 0, 3: 1}  # v2 feeds the head chamber, v4 the rod chamber
    return tuple(Opening(4 + i, 9 + i, commands[i],
                         (Edge(1.0, v, rates[i], fed.get(i, -1),
                               jumps[fed[i]] if i in fed else 0.0),))
                 for i, v in enumerate(p.rig.valves))


def spool_valve_openings(x: Any, Pp: Any, command: Any, p: Any) -> tuple[Opening, ...]:
    """The four-way valve's spool (state 4, rate 5) with its clipped ``command`` (V): its
    four metering edges (P->A and B->T opened by x > 0, A->T and P->B by x < 0); ``Pp``
    the pump pressure (Pa)."""
    rates, jumps = _edge_rates(x, Pp, p), _jumps(x, p)
    valve = p.rig.conventional
    fed = {1: 0, 3: 1}  # P->A (as v2) feeds the head chamber, P->B (as v4) the rod chamber
    edges = tuple(Edge(float(e), valve, rates[i] * (valve.port_ratio if i in B_PORT else 1.0),
                       fed.get(i, -1), jumps[fed[i]] if i in fed else 0.0)
                  for i, e in enumerate(SPOOL_EDGES) if e)
    return (Opening(4, 5, command, edges),)


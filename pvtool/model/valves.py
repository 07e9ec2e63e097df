"""Valve flow maps, their inverse, and the second-order opening dynamics.

Flow map of valve i (docs/EQUATIONS.md, "Plant"): ``Qv_i = K_i(x_i) reg_sqrt(dP_i)`` with

* ``reg_sqrt(dP) = dP / (dP^2 + dPt^2)^(1/4)``: the turbulent orifice law
  sign(dP) sqrt|dP| with a laminar region |dP| < dPt, smooth and NaN-free for AD;
* ``K_i(x)``: piecewise linear in the opening above the deadband, ``s = x - deadband``,
  through the points ``(opening_grid[j], K[j])``, zero for ``s <= 0`` and flat beyond
  the last point. Written as a sum of clipped ramps, so it is valid for numbers and
  CasADi symbols and linear in the knots ``K`` (identification relies on that).

A valve prepared for the engine (:func:`prepare_valve`, once per chunk) holds its table
as :class:`Clamps`, the same map with one subtraction fewer per segment
(:func:`clamp_sum`), and its inverse as segments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pvtool.model import ops
from pvtool.model.params import CheckValves, ConventionalValve, Valve, ValveDynamics

#: Slope floor of the inverse map on flat table segments, m^3/s/sqrt(Pa) per V.
_INVERSE_SLOPE_FLOOR = 1e-12

#: Eq. (4) as an incidence matrix: the sign of each valve's flow Qv1..Qv5 (positive in
#: the directions of :func:`valve_pressure_drops`) in the head chamber's net inflow Q1
#: (row 0) and in the rod chamber's net outflow Q2 (row 1).
FLOW_INCIDENCE = ((-1.0, 1.0, -1.0, 0.0, 0.0), (0.0, 0.0, -1.0, -1.0, 1.0))

#: The four-way valve's spool as cartridges v1..v5: the direction of the spool (``+1``
#: extend, ``-1`` retract, 0 never) that opens the path of each cartridge: P->A is v2,
#: B->T v5 (extend), A->T v1 and P->B v4 (retract); there is no cross-port path (v3).
SPOOL_EDGES = (-1, 1, 0, -1, 1)
#: Indices (0-based) of the valves that take flow from the supply: v2 and v4 (the spool's
#: P->A and P->B edges).
SUPPLY_VALVES = (1, 3)
#: Indices of the four-way valve's B-port paths (P->B as v4, B->T as v5), whose gain is
#: ``port_ratio`` times the A-port paths' (:class:`~pvtool.model.params.ConventionalValve`).
B_PORT = (3, 4)


def reg_sqrt(dP: Any, dPt: Any) -> Any:
    """Regularised signed square root in sqrt(Pa): dP / (dP^2 + dPt^2)^(1/4)."""
    return dP / ops.sqrt(ops.sqrt(dP * dP + dPt * dPt))


def reg_sqrt_slope(dP: Any, dPt: Any) -> Any:
    """d reg_sqrt / d dP in 1/sqrt(Pa): (dP^2/2 + dPt^2) / (dP^2 + dPt^2)^(5/4).

    Largest at dP = 0 (1/sqrt(dPt)): the laminar conductance that sets the stiffness of
    the chamber pressure dynamics.
    """
    s2 = dP * dP + dPt * dPt
    return (0.5 * dP * dP + dPt * dPt) / (s2 * ops.sqrt(ops.sqrt(s2)))


@dataclass(frozen=True)
class TableSegments:
    """A flow table as segments: ``start`` and ``width`` (V) and ``slope`` of each segment
    (m^3/s/sqrt(Pa) per V). Precomputing them once per run keeps the per-step cost low."""

    start: tuple[Any, ...]
    width: tuple[Any, ...]
    slope: tuple[Any, ...]


@dataclass(frozen=True)
class InverseSegments:
    """The inverse of a flow table as segments: ``K_start`` and ``dK`` (m^3/s/sqrt(Pa))
    and ``inv_slope`` (V per m^3/s/sqrt(Pa)) of each segment, flat segments floored."""

    K_start: tuple[Any, ...]
    dK: tuple[Any, ...]
    inv_slope: tuple[Any, ...]


@dataclass(frozen=True)
class Clamps:
    """A non-decreasing piecewise-linear map as clamps (:func:`clamp_sum`): the breakpoints
    ``lo`` and ``hi`` of each segment, its ``slope``, and ``offset = sum_j slope_j lo_j``."""

    lo: tuple[Any, ...]
    hi: tuple[Any, ...]
    slope: tuple[Any, ...]
    offset: Any


def clamps(start: Sequence[Any], width: Sequence[Any], slope: Sequence[Any]) -> Clamps:
    """The :class:`Clamps` of the segments ``start``, ``width``, ``slope``."""
    offset = 0.0
    for a, k in zip(start, slope, strict=True):
        offset = offset + k * a
    return Clamps(tuple(start), tuple(a + w for a, w in zip(start, width, strict=True)),
                  tuple(slope), offset)


def clamp_sum(u: Any, c: Clamps) -> Any:
    """``max(sum_j slope_j clip(u, lo_j, hi_j) - offset, 0)``.

    For non-negative slopes and ``lo[0] = 0`` this is the segment sum
    ``sum_j slope_j clip(u - lo_j, 0, hi_j - lo_j)`` of :func:`segments_gain` (zero for
    ``u <= 0``), without its subtraction per segment: the engine evaluates every valve's
    table in every RK4 stage (1.08x faster, BENCHMARKS.md). Non-decreasing in
    ``u`` to the last bit, as each term is. Not for the inverse: a flat segment's floored
    slope (1e12 V per m^3/s/sqrt(Pa)) would make ``offset`` large enough to cost the
    command its last 1e-11 V.
    """
    out = 0.0 * u
    for a, b, k in zip(c.lo, c.hi, c.slope, strict=True):
        out = out + k * ops.clip(u, a, b)
    return ops.fmax(out - c.offset, 0.0)


@dataclass(frozen=True)
class PreparedValve:
    """A valve with its table as :class:`Clamps`, its inverse as segments, its full-open
    gain ``K_full`` and steepest slope, computed once per run (see :func:`prepare_valve`)."""

    deadband: Any
    v_min: Any
    v_max: Any
    segments: Clamps
    inverse: InverseSegments
    K_full: Any
    slope_max: Any
    port_ratio: Any = 1.0


def table_segments(grid: Sequence[Any], K: Sequence[Any]) -> TableSegments:
    """Segments of the table through ``(grid[j], K[j])``."""
    n = len(grid) - 1
    width = tuple(grid[j + 1] - grid[j] for j in range(n))
    return TableSegments(tuple(grid[:-1]), width,
                         tuple((K[j + 1] - K[j]) / width[j] for j in range(n)))


def segments_gain(s: Any, seg: TableSegments) -> Any:
    """Table value at opening ``s`` (V): sum of slope_j clip(s - start_j, 0, width_j)."""
    out = 0.0 * s
    for a, w, k in zip(seg.start, seg.width, seg.slope, strict=True):
        out = out + k * ops.clip(s - a, 0.0, w)
    return out


def table_gain(s: Any, grid: Sequence[Any], K: Sequence[Any]) -> Any:
    """Piecewise-linear table through ``(grid[j], K[j])`` at opening ``s`` (V).

    ``K[0]`` is taken as 0 (closed at the deadband edge): zero for ``s <= grid[0] = 0``,
    constant ``K[-1]`` beyond ``grid[-1]``.
    """
    return segments_gain(s, table_segments(grid, K))


def table_basis(s: Any, grid: Sequence[Any]) -> list[Any]:
    """Weights ``w_j(s)``, j = 1..n-1, with ``table_gain(s) = sum_j w_j K[j]`` (K[0] = 0).

    The map is linear in the knots; identification uses these as regressors.
    """
    n = len(grid) - 1
    r = [ops.clip(s - grid[j], 0.0, grid[j + 1] - grid[j]) / (grid[j + 1] - grid[j])
         for j in range(n)]
    return [r[j - 1] - (r[j] if j < n else 0.0) for j in range(1, n + 1)]


def table_basis_rows(s: np.ndarray, grid: Sequence[float]) -> np.ndarray:
    """:func:`table_basis` of numeric openings ``s`` (V, shape (m,)) as one array of shape
    (n-1, m), computed for all knots at once (the same operations, so the same values)."""
    g = np.asarray(grid, dtype=np.float64)
    d = (g[1:] - g[:-1])[:, None]
    r = np.subtract(np.asarray(s, dtype=np.float64)[None, :], g[:-1, None])
    np.maximum(r, 0.0, out=r)
    np.minimum(r, d, out=r)
    np.divide(r, d, out=r)
    r[:-1] -= r[1:]
    return r


def inverse_segments(grid: Sequence[Any], K: Sequence[Any]) -> InverseSegments:
    """Segments of the inverse of the table through ``(grid[j], K[j])``."""
    n = len(grid) - 1
    dK = tuple(ops.fmax(K[j + 1] - K[j], _INVERSE_SLOPE_FLOOR * (grid[j + 1] - grid[j]))
               for j in range(n))
    return InverseSegments(tuple(K[:-1]), dK,
                           tuple((grid[j + 1] - grid[j]) / dK[j] for j in range(n)))


def prepare_valve(valve: Valve | ConventionalValve) -> PreparedValve:
    """Valve with its table as :class:`Clamps` and its inverse as segments (conventional:
    v_min = -v_max)."""
    v_min = getattr(valve, "v_min", -valve.v_max)
    seg = table_segments(valve.opening_grid, valve.K)
    inv = inverse_segments(valve.opening_grid, valve.K)
    return PreparedValve(valve.deadband, v_min, valve.v_max,
                         clamps(seg.start, seg.width, seg.slope),
                         inv,
                         segments_gain(valve.v_max - valve.deadband, seg), _max_slope(seg),
                         getattr(valve, "port_ratio", 1.0))


def _max_slope(seg: TableSegments) -> Any:
    out = seg.slope[0]
    for k in seg.slope[1:]:
        out = ops.fmax(out, k)
    return out


def flow_gain_bound(x: Any, valve: Valve | ConventionalValve | PreparedValve) -> Any:
    """Cheap upper bound of K(x) (m^3/s/sqrt(Pa)): min(K_full, max slope * (x - deadband)),
    valid for any monotone table starting at 0 at the deadband."""
    prep = valve if isinstance(valve, PreparedValve) else prepare_valve(valve)
    return ops.fmin(prep.K_full, prep.slope_max * ops.fmax(x - prep.deadband, 0.0))


def flow_gain(x: Any, valve: Valve | ConventionalValve | PreparedValve) -> Any:
    """K(x) in m^3/s/sqrt(Pa) at virtual opening ``x`` (V)."""
    if isinstance(valve, PreparedValve):
        return clamp_sum(x - valve.deadband, valve.segments)
    return segments_gain(x - valve.deadband, table_segments(valve.opening_grid, valve.K))


def inverse_flow_gain(K_des: Any, valve: Valve | ConventionalValve | PreparedValve) -> Any:
    """Opening x (V) with K(x) = ``K_des``; 0 V (closed) for ``K_des <= 0``.

    Flat table segments get a tiny slope so that the inverse is single-valued; requests
    beyond the full-open gain return the largest grid opening.
    """
    inv = valve.inverse if isinstance(valve, PreparedValve) else inverse_segments(
        valve.opening_grid, valve.K)
    s = 0.0 * K_des
    for k0, dk, slope in zip(inv.K_start, inv.dK, inv.inv_slope, strict=True):
        s = s + slope * ops.clip(K_des - k0, 0.0, dk)
    return ops.if_else(K_des > 0, valve.deadband + s, 0.0 * K_des)


def full_open_gain(valve: Valve | ConventionalValve | PreparedValve) -> Any:
    """K at full opening (command ``v_max``) in m^3/s/sqrt(Pa)."""
    if isinstance(valve, PreparedValve):
        return valve.K_full
    return flow_gain(valve.v_max, valve)


def orifice_flow(dP: Any, x: Any, valve: Valve | ConventionalValve | PreparedValve,
                 dPt: Any) -> Any:
    """Flow in m^3/s through a valve at opening ``x`` (V) and pressure drop ``dP`` (Pa)."""
    return flow_gain(x, valve) * reg_sqrt(dP, dPt)


def valve_pressure_drops(P1: Any, P2: Any, Ps: Any, Pt: Any) -> tuple[Any, ...]:
    """Pressure drops (Pa) across v1..v5 in their positive flow directions.

    v1: P1 -> Pt, v2: Ps -> P1, v3: P1 -> P2, v4: Ps -> P2, v5: P2 -> Pt.
    """
    return (P1 - Pt, Ps - P1, P1 - P2, Ps - P2, P2 - Pt)


def programmable_valve_flows(P1: Any, P2: Any, Ps: Any, Pt: Any, x: Sequence[Any],
                             valves: Sequence[Valve], dPt: Any) -> tuple[Any, ...]:
    """Flows Qv1..Qv5 (m^3/s) of the five cartridge valves at openings ``x`` (V)."""
    dps = valve_pressure_drops(P1, P2, Ps, Pt)
    return tuple(orifice_flow(dp, xi, v, dPt) for dp, xi, v in zip(dps, x, valves,
                                                                   strict=True))


def check_valve_flow(P: Any, Pt: Any, cv: CheckValves) -> Any:
    """Make-up flow (m^3/s) of an anti-cavitation check valve from tank (``Pt``, Pa) into
    a chamber at pressure ``P`` (Pa): ``G max(Pt - P_crack - P, 0)``, zero while the
    chamber is above tank pressure minus the cracking pressure, then linear in the
    pressure below it (a poppet opening in proportion to the excess pressure drop).

    Not in the paper, whose circuit has none; the plant adds these flows to Eq. (4)
    (:meth:`pvtool.model.plant.Plant.signals`).
    """
    return cv.G * ops.fmax(Pt - cv.P_crack - P, 0.0)


def spool_map(pos: Any, neg: Any, zero: Any) -> tuple[Any, ...]:
    """Per cartridge v1..v5 the spool-side value of its path (:data:`SPOOL_EDGES`):
    ``pos`` for the paths the extending spool opens, ``neg`` for the retracting ones,
    ``zero`` for the cross-port (v3)."""
    return tuple(pos if e > 0 else neg if e < 0 else zero for e in SPOOL_EDGES)


def spool_openings(x_spool: Any) -> tuple[Any, ...]:
    """Equivalent cartridge openings (or commands) v1..v5 (V) of a spool opening
    ``x_spool`` (V, > 0 extends): max(x, 0) on the extend paths, max(-x, 0) on the
    retract paths, 0 on the cross-port."""
    return spool_map(ops.fmax(x_spool, 0.0), ops.fmax(-x_spool, 0.0), 0.0 * x_spool)


def port_scaled(values: Sequence[Any], valve: ConventionalValve | PreparedValve
                ) -> tuple[Any, ...]:
    """Per-path values v1..v5 of the four-way valve with the B-port paths (:data:`B_PORT`)
    times the valve's ``port_ratio`` (B-port to A-port gain)."""
    r = valve.port_ratio
    return tuple(v * r if i in B_PORT else v for i, v in enumerate(values))


def conventional_valve_flows(P1: Any, P2: Any, Ps: Any, Pt: Any, x_spool: Any,
                             valve: ConventionalValve, dPt: Any) -> tuple[Any, ...]:
    """Flows of a four-way valve with linked orifices, expressed as Qv1..Qv5 (m^3/s).

    Spool ``x_spool`` > 0 opens P->A (as v2) and B->T (as v5); < 0 opens A->T (as v1)
    and P->B (as v4). There is no cross-port path (Qv3 = 0); see :data:`SPOOL_EDGES`.
    The B-port paths have ``port_ratio`` times the table's gain (1: a symmetric spool).
    """
    dps = valve_pressure_drops(P1, P2, Ps, Pt)
    return port_scaled(tuple(orifice_flow(dp, x, valve, dPt) if e else x for dp, x, e in
                             zip(dps, spool_openings(x_spool), SPOOL_EDGES, strict=True)),
                       valve)


def valve_state_matrix(dyn: ValveDynamics) -> np.ndarray:
    """System matrix (3 x 3) of the valve opening ``[x, xd]`` (V, V/s) augmented with its
    held command ``v`` (V), ``d/dt [x, xd, v] = A [x, xd, v]``, of the second-order
    dynamics wv^2 / (s^2 + 2 zv wv s + wv^2), Eq. (6); ``expm(A dt)`` is its exact
    zero-order-hold discretisation."""
    wv, zv = dyn.wv, dyn.zv
    return np.array([[0.0, 1.0, 0.0], [-wv * wv, -2.0 * zv * wv, wv * wv], [0.0, 0.0, 0.0]])


def valve_acceleration(x: Any, xd: Any, v: Any, dyn: ValveDynamics) -> Any:
    """Opening acceleration (V/s^2) of wv^2/(s^2 + 2 zv wv s + wv^2) driven by ``v`` (V),
    Eq. (6)."""
    return dyn.wv**2 * (v - x) - 2.0 * dyn.zv * dyn.wv * xd

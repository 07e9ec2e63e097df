"""How many RK4 substeps a control period gets, and where it is split: the engine's step
choice (docs/engine.md, "Step control").

Three bounds, each evaluated at the period's start from the state, the held commands and
the state derivative, before the period is integrated:

* **stability**: ``lambda h / n <= stability`` for the plant's stiffness bound lambda
  (:meth:`~pvtool.model.plant.Plant.stiffness_bound`);
* **valve transients** (accuracy): with the command held, each valve opening relaxes
  towards it along the modes of Eq. (6); RK4 with a step ``tau`` misses such a mode by
  about ``(lambda_v tau)^5 / 120`` of its amplitude ``|x - v| + |xd| / lambda_v``
  (lambda_v the valve's fastest pole) per step, ``n`` steps by ``n`` times that, and an
  opening error ``dx`` moves a chamber pressure by up to ``rate * slope * dx`` per
  second (the edge's :class:`~pvtool.model.openings.Edge` rate times its table's
  steepest slope). Over the period that is a pressure error ``E_v / n^4`` (Pa);
* **deadband crossings** (accuracy): where an opening crosses a deadband within the
  period, the table's slope jumps from 0 and the chamber pressure rate gets a kink of
  strength ``J = rate * slope_0 * |xd|`` (Pa/s^2), and a supply path's load-sense
  switch makes the pump pressure rate jump by ``H`` (Pa/s, the edge's ``jump``). RK4
  across a kink is first order in the step, across a jump zeroth: the errors are up to
  ``J tau^2 / 24`` and ``H tau / 3`` (Simpson's rule on a ramp or a step that starts
  inside the step). The crossing's time is known in advance (the opening's path under
  the held command, a Taylor polynomial of Eq. (6)): when the strongest crossing would
  cost more than the tolerance, the period is split there into two runs of ``n``
  substeps, the load sense held on each side as it is there; the other crossings count
  with their errors.

The count is the smallest of ``substep_options`` that meets all of them with the
pressure tolerance ``pressure_tol`` (Pa per period, :class:`~pvtool.sim.config.SimConfig`).
Every period evaluates the first two (:func:`first_index`) and whether an opening's path
crosses a deadband (:func:`may_cross`); only a period where one does evaluates the
crossings (:func:`choose`). The table's other knots, where its slope changes less (none on
the bundled rig's linear tables), and the end of the table are not tracked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca

from pvtool.model import ops
from pvtool.model.openings import Opening
from pvtool.model.params import ValveDynamics

#: Taylor order of an opening's path over a period: at wv h = 0.35 (1 ms) order 6 places
#: a crossing within about 1e-10 s, where a load-sense jump of 1e8 Pa/s costs 0.01 Pa.
PATH_ORDER = 6
#: Bisections of the period for a crossing's time, then Newton steps within the bracket
#: (1/16 of the period, where the path is nearly linear: each step squares the error).
BISECTIONS = 4
NEWTON_STEPS = 4


def valve_pole(dyn: ValveDynamics) -> Any:
    """The magnitude of the valve dynamics' fastest pole (1/s): wv (zv + sqrt(zv^2 - 1)),
    or wv when underdamped."""
    return dyn.wv * (dyn.zv + ops.sqrt(ops.fmax(dyn.zv**2 - 1.0, 0.0)))


def opening_path(x: Any, xd: Any, v: Any, dyn: ValveDynamics) -> tuple[Any, ...]:
    """Taylor coefficients (the opening and its time derivatives up to
    :data:`PATH_ORDER`, each divided by its factorial: V, V/s, V/s^2, ...) of an opening
    at ``x`` (V) moving at ``xd`` (V/s) under the held command ``v`` (V), Eq. (6)."""
    w2, d = dyn.wv * dyn.wv, 2.0 * dyn.zv * dyn.wv
    der = [x, xd, w2 * (v - x) - d * xd]
    while len(der) <= PATH_ORDER:
        der.append(-w2 * der[-2] - d * der[-1])
    return tuple(a / math.factorial(k) for k, a in enumerate(der))


def path_at(c: Sequence[Any], t: Any) -> Any:
    """The path ``c`` (:func:`opening_path`) at time ``t`` (s) after the period's start."""
    out = c[-1]
    for a in reversed(c[:-1]):
        out = a + t * out
    return out


def path_rate(c: Sequence[Any], t: Any) -> Any:
    """The path's rate (V/s) at time ``t`` (s)."""
    out = (len(c) - 1) * c[-1]
    for k in range(len(c) - 2, 0, -1):
        out = k * c[k] + t * out
    return out


def crossing_time(c: Sequence[Any], level: Any, h: Any) -> Any:
    """When (s) the path ``c`` crosses ``level`` (V) within the period ``h`` (s), if it
    ends the period on the other side; otherwise ``h``. Bisection first
    (:data:`BISECTIONS`: a valve that reverses within the period crosses late and
    slowly), then Newton's method within the bracket (:data:`NEWTON_STEPS`)."""
    g0, gh = c[0] - level, path_at(c, h) - level
    lo, hi = 0.0 * h, h
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        after = (path_at(c, mid) - level) * g0 > 0  # the crossing is after mid
        lo, hi = ops.if_else(after, mid, lo), ops.if_else(after, hi, mid)
    t = 0.5 * (lo + hi)
    for _ in range(NEWTON_STEPS):
        rate = path_rate(c, t)
        step = t - (path_at(c, t) - level) / ops.if_else(rate != 0, rate, 1.0)
        t = ops.clip(step, lo, hi)
    return ops.if_else(g0 * gh < 0, t, h)


@dataclass(frozen=True)
class Crossing:
    """A deadband an opening's path may cross within the period: its level (V), the
    kink's strength ``J`` (Pa/s^2) and the load-sense jump ``H`` (Pa/s), both 0 when the
    path does not cross it, the load-sense path it switches (``fed``, -1 none) and
    whether that path is open at the period's start (``open0``)."""

    path: Sequence[Any]
    level: Any
    J: Any
    H: Any
    fed: int
    open0: Any

    def error(self, tau: Any) -> Any:
        """The pressure error (Pa) of an RK4 step of length ``tau`` (s) across it."""
        return self.J * tau * tau / 24.0 + self.H * tau / 3.0


def crossings(o: Opening, c: Sequence[Any], xh: Any, h: Any) -> list[Crossing]:
    """The deadbands of opening ``o`` (one per edge side: a spool's A and B ports share
    theirs) with its path ``c``, at ``xh`` at the period's end ``h`` (s)."""
    zero = 0.0 * h
    speed = ops.fabs(c[1]) + 2.0 * ops.fabs(c[2]) * h  # a bound over the period
    out = []
    for sign in sorted({e.sign for e in o.edges}):
        side = [e for e in o.edges if e.sign == sign]
        level = sign * side[0].valve.deadband
        crossed = (c[0] - level) * (xh - level) < 0
        J = sum(e.rate * ops.fabs(e.valve.segments.slope[0]) for e in side) * speed
        H = sum(e.jump for e in side)
        fed = max(e.fed for e in side)
        out.append(Crossing(c, level, ops.if_else(crossed, J, zero),
                            ops.if_else(crossed, H, zero), fed,
                            sign * c[0] > side[0].valve.deadband))
    return out


def transient_error(o: Opening, x: Any, xd: Any, lam: Any, h: Any) -> Any:
    """The pressure error (Pa) one RK4 step over ``h`` (s) makes of the transient of
    opening ``o`` at ``x`` (V) moving at ``xd`` (V/s) towards its command:
    ``(lam h)^5 / 120`` of the amplitude ``|x - v| + |xd| / lam`` (``lam`` the valve's
    fastest pole, 1/s; ``n`` steps: ``1/n^4`` of that), which moves a chamber pressure by
    up to ``rate * slope * dx`` per second, over the edges open at the period's start or
    towards its command."""
    dx = (lam * h) ** 5 / 120.0 * (ops.fabs(x - o.command) + ops.fabs(xd) / lam)
    out = 0.0 * h
    for e in o.edges:
        open_ = ops.fmax(e.sign * x, e.sign * o.command) > e.valve.deadband
        out = out + ops.if_else(open_, e.rate * e.valve.slope_max * dx * h, 0.0 * h)
    return out


def may_cross(openings: Sequence[Opening], x: Any, dyn: ValveDynamics, h: Any) -> Any:
    """Whether an opening's path (to the fourth order: what one RK4 step follows) ends
    the period ``h`` (s) from the state ``x`` on the other side of one of its deadbands
    (SX: 1 or 0)."""
    out = 0.0
    for o in openings:
        c = opening_path(x[o.i_x], x[o.i_xd], o.command, dyn)[:5]
        xh = path_at(c, h)
        for sign, valve in {(e.sign, id(e.valve)): (e.sign, e.valve)
                            for e in o.edges}.values():
            L = sign * valve.deadband
            out = out + ((c[0] - L) * (xh - L) < 0)
    return out > 0


@dataclass(frozen=True)
class Choice:
    """A period's step choice: ``index`` of the
    :func:`~pvtool.sim.substeps.period_integrator` branch (SX: the substep option, plus
    their number when the period is split), the split time ``t_split`` (s) and the
    load-sense paths held before and after it (``fed_before``, ``fed_after``: 1 open, 0
    closed, -1 from the openings)."""

    index: Any
    t_split: Any
    fed_before: Any
    fed_after: Any


def _index(options: Sequence[int], fails: Any) -> Any:
    """The index of the first option ``n`` for which ``fails(n)`` is false (the last one
    if all fail); ``fails`` must be monotone (failing less with more substeps)."""
    return sum(fails(n) for n in options[:-1])


def first_index(openings: Sequence[Opening], x: Any, lam: Any, dyn: ValveDynamics, h: Any,
                config: Any) -> Any:
    """The index into the sorted ``substep_options`` of ``config``
    (:class:`~pvtool.sim.config.SimConfig`) that a period of length ``h`` (s) from the
    state ``x`` needs for stability (stiffness bound ``lam``, 1/s) and for the valve
    transients of its ``openings`` (:mod:`pvtool.model.openings`) at ``pressure_tol``."""
    opts, tol = sorted(config.substep_options), config.pressure_tol
    lam_v, E_v = valve_pole(dyn), 0.0 * h
    for o in openings:
        E_v = E_v + transient_error(o, x[o.i_x], x[o.i_xd], lam_v, h)
    return ca.fmax(_index(opts, lambda n: lam * h / n > config.stability),
                   _index(opts, lambda n: E_v / n**4 > tol))


def choose(openings: Sequence[Opening], x: Any, i0: Any, dyn: ValveDynamics, h: Any,
           config: Any) -> Choice:
    """The step choice of a period of length ``h`` (s) from the plant state ``x`` in
    which an opening crosses a deadband, given the index ``i0`` of
    :func:`first_index`, with the ``pressure_tol`` and ``substep_options`` of
    ``config``."""
    opts, tol = sorted(config.substep_options), config.pressure_tol
    cands = []
    for o in openings:
        c = opening_path(x[o.i_x], x[o.i_xd], o.command, dyn)
        cands += crossings(o, c, path_at(c, h), h)
    tau = h / sum((i0 == k) * n for k, n in enumerate(opts))
    best, sel = 0.0 * h, [0.0 * h] * len(cands)
    for k, cr in enumerate(cands):  # the crossing that would cost most
        err = cr.error(tau)
        sel = [ops.if_else(err > best, float(j == k), s) for j, s in enumerate(sel)]
        best = ops.fmax(best, err)
    split = best > tol
    sel = [split * s for s in sel]
    J = sum((1.0 - s) * cr.J for s, cr in zip(sel, cands, strict=True))
    H = sum((1.0 - s) * cr.H for s, cr in zip(sel, cands, strict=True))
    index = ca.fmax(i0, _index(opts, lambda n: J * (h / n) ** 2 / 24.0 + H * h / n / 3.0
                               > tol))
    path = [sum(s * a for s, a in zip(sel, coef, strict=True))
            for coef in zip(*(cr.path for cr in cands), strict=True)]
    t_split = ops.if_else(split, crossing_time(
        path, sum(s * cr.level for s, cr in zip(sel, cands, strict=True)), h), h)
    before, after = [], []
    for f in (0, 1):
        on = sum((s for s, cr in zip(sel, cands, strict=True) if cr.fed == f), 0.0 * h)
        open0 = sum((s * cr.open0 for s, cr in zip(sel, cands, strict=True) if cr.fed == f),
                    0.0 * h)
        before.append(ops.if_else(on > 0.5, open0, -1.0))
        after.append(ops.if_else(on > 0.5, 1.0 - open0, -1.0))
    return Choice(index + split * len(opts), t_split, ca.vertcat(*before), ca.vertcat(*after))

"""A control period's RK4 substeps as CasADi functions: ``n`` equal substeps over the
period, or the period split at a time ``t_s`` into two runs of ``n`` equal substeps
(:mod:`pvtool.sim.stepchoice` says which), all in one conditional function that the
period calls with the chosen index.

Every branch calls the same run of ``n`` substeps (:func:`runs`, generated once for each
count): the engine's C code then stays about as large as with plain runs alone, which
matters beyond its size, as gcc inlines less in a larger translation unit (a larger one
ran a controller's code 1.4x slower).

A split period's runs take the load-sense paths ``fed`` (two entries, head and rod
chamber: 1 open, 0 closed, -1 from the openings, :func:`~pvtool.model.openings.fed_path`):
it holds the path its crossing switches as it is on each side, so that no RK4 stage next
to the split sees the other side's pump pressure rate. The other runs take the load
sense from the openings, as the plant's equations have it (and with two selections
fewer in every evaluation of them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca


def rk4_functions(ode: ca.Function, name: str, options: dict) -> tuple[ca.Function,
                                                                        ca.Function]:
    """The RK4 substep of the plant's right-hand side ``ode`` (SX, ``(x, u, pd, e, ...)``
    with further inputs passed on, the load sense ``fed``): from a given first stage,
    ``{name}k1(x, k1, u, h, pd, e, ...)``, and a whole one, ``{name}(x, u, h, pd, e,
    ...)``, of length ``h`` (s); ``options`` of the CasADi functions."""
    sizes = [ode.size1_in(i) for i in range(ode.n_in())]
    x, u, pd, e, *more = (ca.SX.sym(f"a{i}", n) for i, n in enumerate(sizes))
    k1, h = ca.SX.sym("k1", sizes[0]), ca.SX.sym("h")

    def f(y):
        return ode(y, u, pd, e, *more)

    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    rk4_k1 = ca.Function(f"{name}k1", [x, k1, u, h, pd, e, *more],
                         [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], options)
    substep = ca.Function(name, [x, u, h, pd, e, *more],
                          [rk4_k1(x, f(x), u, h, pd, e, *more)], options)
    return rk4_k1, substep


def _symbols(substep: ca.Function, names: Sequence[str]) -> list[ca.MX]:
    """MX symbols of the integrators' arguments (sizes from ``substep``'s)."""
    n_x, n_u = substep.size1_in(0), substep.size1_in(1)
    size = {"x": n_x, "k1": n_x, "u": n_u, "h": 1, "ts": 1, "fed": 2, "fa": 2, "fb": 2,
            "pd": substep.size1_in(3), "e": substep.size1_in(4)}
    return [ca.MX.sym(k, size[k]) for k in names]


def runs(pf: Any, counts: Sequence[int], held: bool = False) -> dict[int, ca.Function]:
    """``pv_run{n}(x, k1, u, h, pd, e) -> x_end`` for each count ``n``: ``n`` RK4
    substeps over ``h`` (s) from ``x`` with its derivative ``k1`` (calls one after the
    other, not ``mapaccum``, which would copy the parameters for every step); with
    ``held``, ``pv_held{n}(x, k1, u, h, pd, e, fed)`` with the load sense ``fed``. ``pf``
    holds the plant's ``rk4_k1``, ``substep``, ``rk4_fed`` and ``substep_fed``
    (:class:`~pvtool.sim.engine.Engine`)."""
    rk4_k1, substep = (pf.rk4_fed, pf.substep_fed) if held else (pf.rk4_k1, pf.substep)
    names = ("x", "k1", "u", "h", "pd", "e") + (("fed",) if held else ())
    out = {}
    for n in sorted(set(counts)):
        syms = _symbols(pf.substep, names)
        x, k1, u, h, pd, e, *fed = syms
        x = rk4_k1(x, k1, u, h / n, pd, e, *fed)
        for _ in range(n - 1):
            x = substep(x, u, h / n, pd, e, *fed)
        out[n] = ca.Function(f"pv_{'held' if held else 'run'}{n}", syms, [x])
    return out


def fixed_integrator(pf: Any, n: int) -> ca.Function:
    """``pv_int{n}(x, k1, u, h, pd, e) -> x_next``: ``n`` equal substeps over the period
    (arguments as in :func:`period_integrator`), the load sense from the openings."""
    syms = _symbols(pf.substep, ("x", "k1", "u", "h", "pd", "e"))
    return ca.Function(f"pv_int{n}", syms, [runs(pf, (n,))[n](*syms)])


def period_integrator(pf: Any, run: dict[int, ca.Function], options: Sequence[int],
                      refine: int = 1) -> ca.Function:
    """``pv_int(index, x, k1, u, h, t_s, fed_a, fed_b, pd, e) -> x_next``: the plant
    integrated over a period of length ``h`` (s) from ``x`` with derivative ``k1``,
    commands ``u``, parameters ``pd`` and plant inputs ``e``.

    ``index`` ``i < len(options)``: ``options[i]`` equal substeps; ``len(options) + i``:
    the period split at ``t_s`` (s), ``options[i]`` substeps on each side, the load-sense
    paths ``fed_a`` before and ``fed_b`` after the split. Every count is multiplied by
    ``refine`` (a finer run of the same choice). ``run`` holds the runs of
    :func:`runs` of those counts, ``pf`` the plant's functions.
    """
    syms = _symbols(pf.substep, ("x", "k1", "u", "h", "ts", "fa", "fb", "pd", "e"))
    x, k1, u, h, ts, fa, fb, pd, e = syms
    counts = [n * refine for n in options]
    held = runs(pf, counts, held=True)
    branches = [ca.Function(f"pv_int{m}", syms, [run[m](x, k1, u, h, pd, e)])
                for m in counts]
    for m in counts:
        xs = held[m](x, k1, u, ts, pd, e, fa)
        branches.append(ca.Function(f"pv_split{m}", syms, [
            held[m](xs, pf.ode_fed(xs, u, pd, e, fb), u, h - ts, pd, e, fb)]))
    return ca.Function.conditional("pv_int", branches[:-1], branches[-1])


def adaptive_integrator(pf: Any, options: Sequence[int], refine: int = 1) -> ca.Function:
    """``pv_adapt(index, x, k1, u, h, pd, e) -> (x_next, n_sub)``: the period integrated
    with ``options[index]`` equal substeps, or, for ``index = len(options) + i`` (an
    opening crosses a deadband in the period), as ``pf.split_fn`` chooses from the count
    ``options[i]``: split at the crossing or with more substeps
    (:func:`period_integrator`). ``n_sub`` is the number of substeps taken. ``pf`` holds
    the plant functions of :class:`~pvtool.sim.engine.Engine`."""
    syms = _symbols(pf.substep, ("x", "k1", "u", "h", "pd", "e"))
    x, k1, u, h, pd, e = syms
    counts = [n * refine for n in options]
    run = runs(pf, counts)
    branches = [ca.Function(f"pv_plain{m}", syms, [run[m](x, k1, u, h, pd, e), m])
                for m in counts]
    integrate = period_integrator(pf, run, options, refine)
    for i, m in enumerate(counts):
        index, ts, fa, fb = pf.split_fn(x, u, pd, e, h, i)
        n_sub = sum((index == k) * n for k, n in enumerate(counts + [2 * n for n in counts]))
        branches.append(ca.Function(f"pv_cross{m}", syms, [
            integrate(index, x, k1, u, h, ts, fa, fb, pd, e), n_sub]))
    return ca.Function.conditional("pv_adapt", branches[:-1], branches[-1])

"""The chamber-pressure model of the output-error stage and of the validation.

The chamber pressures are simulated from the measured motion and commands (Eqs. (3)-(4),
docs/EQUATIONS.md, "Plant") with the valve dynamics included:

* inputs per sample interval ``[t_k, t_k+1]``: the valve state ``[x, xd]`` at ``t_k``
  and the held command (the openings inside the interval are the exact zero-order-hold
  response), ``x_L``, ``xLd``, ``Ps``, ``Pt`` interpolated linearly
  (:func:`model_inputs`);
* integration: the two-stage L-stable Rosenbrock method ROS2 (order 2) with substeps of
  at most ``substep`` s (:class:`~pvtool.identify.settings.OutputErrorSettings`), stable
  for the stiff orifice dynamics at any step;
* parameters ``p = [beta, deadbands (5), knots 1..n-1 of each valve, alpha0]``
  (:class:`Layout`; alpha0 the entrained air, :mod:`pvtool.model.fluid`),
  all inputs of the compiled functions (CasADi SX, compiled with the C compiler and
  cached on disk), as are the valve coefficients and the substep, so that the code
  depends on the rig's structure, the prior's fixed constants and the sample time's
  substep and interval counts only: logs whose sample times differ in their last bits
  share one library;
* size of the generated code: one substep (and its sensitivities) is generated once and
  called in a nested chain (:func:`per_sample`), so the C file does not grow
  with the substeps per sample interval (a 10 Hz log has 400; unrolled, its C file was
  67 MB), nor with the samples per interval or per log.

:class:`PressureModel` runs the model freely over a log (validation) and over the
shooting intervals of ``interval_s`` s, with their sensitivities (output error).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.linalg import expm

from pvtool.codegen.compile import CompileInfo, compile_function
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.settings import OutputErrorSettings
from pvtool.model.chambers import chamber_flows, chamber_volumes, pressure_rates
from pvtool.model.fluid import chamber_moduli
from pvtool.model.params import Rig
from pvtool.model.valves import programmable_valve_flows, valve_state_matrix

#: Shooting intervals per compiled call.
CHUNK = 40
#: Samples per call of the free-run simulator.
RUN_CHUNK = 1000
#: Inputs per sample (see :func:`model_inputs`).
N_IN = 23
#: Inputs per substep (see :func:`substep_inputs`).
N_Q = 9


@dataclass(frozen=True)
class Layout:
    """The order of the parameter vector ``p`` of the compiled functions:
    ``[beta, db1..db5, K_1[1:], ..., K_5[1:], alpha0]`` (``K_i[0] = 0`` is not in it).
    Everything outside this module names the entries (:class:`ParameterSet`) and converts
    with :meth:`vector` and :meth:`named`."""

    grids: tuple[tuple[float, ...], ...]

    @property
    def n_knots(self) -> tuple[int, ...]:
        """Knots per valve, without K[0]."""
        return tuple(len(g) - 1 for g in self.grids)

    @property
    def size(self) -> int:
        """Length of p."""
        return 7 + sum(self.n_knots)

    def _air(self) -> int:
        return 6 + sum(self.n_knots)

    def _knots(self, i: int) -> slice:
        a = 6 + sum(self.n_knots[:i])
        return slice(a, a + self.n_knots[i])

    def vector(self, ps: ParameterSet[Any], dtype: type = float) -> np.ndarray:
        """The entries of ``ps`` in ``p``'s order (each valve's table without ``K[0]``),
        as an array of ``dtype`` (``object`` for statuses)."""
        p = np.zeros(self.size, dtype=dtype)
        p[0] = ps.beta
        p[self._air()] = ps.alpha0
        p[1:6] = ps.deadbands
        for i in range(5):
            p[self._knots(i)] = np.asarray(ps.K[i], dtype=dtype)[1:]
        return p

    def named(self, p: np.ndarray | Sequence[Any], k0: Any = 0.0) -> ParameterSet[Any]:
        """The entries of a vector in ``p``'s order (values, standard errors, statuses)
        by name; each table starts with ``k0`` (the value, error or status of ``K[0]``,
        which ``p`` does not hold)."""
        v = [x.item() if isinstance(x, np.generic) else x for x in list(p)]
        return ParameterSet(beta=v[0], alpha0=v[self._air()], deadbands=tuple(v[1:6]),
                            K=tuple((k0, *v[self._knots(i)]) for i in range(5)))

    def direction(self, *, beta: float = 0.0, alpha0: float = 0.0,
                  deadbands: dict[int, float] | None = None,
                  knots: dict[int, np.ndarray] | None = None) -> np.ndarray:
        """A vector in ``p``'s order with the given entries and zeros elsewhere (the
        column of a parameter of stage 2); ``knots[i]``: valve ``i``'s whole table,
        ``K[0]`` included."""
        p = np.zeros(self.size)
        p[0], p[self._air()] = beta, alpha0
        for i, d in (deadbands or {}).items():
            p[1 + i] = d
        for i, k in (knots or {}).items():
            p[self._knots(i)] = np.asarray(k, dtype=float)[1:]
        return p


def symbolic_rig(rig: Rig, layout: Layout, p: ca.SX) -> Rig:
    """``rig`` with beta, the deadbands, the tables and alpha0 taken from the symbolic
    parameter vector ``p`` of ``layout``."""
    valves = []
    for i, v in enumerate(rig.valves):
        sl = layout._knots(i)
        K = (0.0, *[p[j] for j in range(sl.start, sl.stop)])
        valves.append(dataclasses.replace(v, K=K, deadband=p[1 + i]))
    fluid = dataclasses.replace(rig.fluid, beta=p[0], alpha0=p[layout._air()])
    return dataclasses.replace(rig, fluid=fluid, valves=tuple(valves))


def n_substeps(dt: float, substep: float) -> int:
    """Integration substeps per sample interval of ``dt`` s, each at most ``substep`` s."""
    return max(1, math.ceil(dt / substep - 1e-9))


def valve_coefficients(rig: Rig, dt: float, n_sub: int) -> np.ndarray:
    """Opening at fraction m/n_sub of a sample interval as c0 x + c1 xd + c2 v, for
    m = 0..n_sub: shape (n_sub + 1, 3)."""
    A = valve_state_matrix(rig.valve_dynamics)
    return np.array([expm(A * dt * m / n_sub)[0] for m in range(n_sub + 1)])


def substep_inputs(rig: Rig, dt: float, n_sub: int) -> np.ndarray:
    """The inputs of the substeps m = 0..n_sub-1 of a sample interval of ``dt`` s as one
    column (N_Q n_sub): for each, the valve coefficients (:func:`valve_coefficients`) at
    its start and end, the fractions m / n_sub and (m + 1) / n_sub of the interval where
    they lie, and the substep ``dt / n_sub`` in s."""
    c = valve_coefficients(rig, dt, n_sub)
    m = np.arange(n_sub)
    Q = np.vstack([c[:-1].T, c[1:].T, m / n_sub, (m + 1) / n_sub,
                   np.full(n_sub, dt / n_sub)])
    return Q.ravel(order="F")


def _chain(name: str, parts: list[tuple[ca.Function, int]]) -> ca.Function:
    """Calls of ``parts`` (substep functions ``(X, u, p, Q)``, each covering ``width``
    substeps, ``Q`` their inputs side by side) one after the other, the state passed on."""
    f0 = parts[0][0]
    width = sum(w for _, w in parts)
    X, u = ca.MX.sym("X", f0.size1_in(0)), ca.MX.sym("u", N_IN)
    p, Q = ca.MX.sym("p", f0.size1_in(2)), ca.MX.sym("Q", N_Q, width)
    y, col = X, 0
    for f, w in parts:
        y = f(y, u, p, Q[:, col:col + w])
        col += w
    return ca.Function(name, [X, u, p, Q], [y])


def per_sample(sub: ca.Function, name: str, n_sub: int, base: int = 10) -> ca.Function:
    """The sample step ``(X, u, p, c)`` of ``n_sub`` substeps ``sub(X, u, p, q)``, ``c``
    the column of :func:`substep_inputs`: the nested chain of CasADi's ``mapaccum``
    (base 10: at most 10 calls per level), so the generated code grows with the number
    of digits of ``n_sub``, not with ``n_sub``; ``u`` and ``p`` are passed to every call
    as they are (``mapaccum`` would copy them for every substep)."""
    chain: list[tuple[ca.Function, int]] = []
    f, w, n = sub, 1, n_sub
    while n:
        chain += [(f, w)] * (n % base)
        n //= base
        if n:
            f, w = _chain(f"{name}_x{w * base}", [(f, w)] * base), w * base
    step = _chain(f"{name}_chain", chain)
    X, u = ca.MX.sym("X", sub.size1_in(0)), ca.MX.sym("u", N_IN)
    p, c = ca.MX.sym("p", sub.size1_in(2)), ca.MX.sym("c", N_Q * n_sub)
    return ca.Function(name, [X, u, p, c], [step(X, u, p, ca.reshape(c, N_Q, n_sub))])


def model_inputs(prep: Prepared, start: int = 0, stop: int | None = None) -> np.ndarray:
    """Inputs of the sample steps k -> k+1 for k = start..stop-2 (default: the whole
    log), shape (N_IN, stop - start - 1): x (5), xd (5), v (5) at k; x_L, xLd, Ps, Pt
    at k and k+1 (each pair adjacent)."""
    stop = prep.x.shape[1] if stop is None else stop
    a, b = slice(start, stop - 1), slice(start + 1, stop)
    rows = [prep.x[:, a], prep.xd[:, a], prep.v[:, a]]
    for s in (prep.x_L, prep.xLd, prep.Ps, prep.Pt):
        rows += [s[None, a], s[None, b]]
    return np.vstack(rows)


class PressureModel:
    """Compiled simulators of the chamber pressures for one rig structure and sample time.

    Functions (``p``: parameter vector of :class:`Layout`, ``c``: the substeps' inputs
    of :func:`substep_inputs`):

    * ``run(P0, U, p)``: free run from ``P0`` over the inputs ``U`` (N_IN x m);
    * ``intervals(P0s, U, p)``: every shooting interval of a chunk from its own state;
    * ``sensitivities(P0s, U, p)``: the same plus d P / d P0 and d P / d p.
    """

    def __init__(self, rig: Rig, dt: float, settings: OutputErrorSettings,
                 use_compiler: bool = True) -> None:
        self.rig = rig
        self.dt = dt
        self.layout = Layout(tuple(tuple(v.opening_grid) for v in rig.valves))
        self.n_sub = n_substeps(dt, settings.substep)
        self.L = max(2, int(round(settings.interval_s / dt)))
        # the substep is an input, not a constant of the generated code: logs' sample times
        # differ in their last bits (the median step of 0.001 s logs), and each would
        # compile its own library
        self.coef = substep_inputs(rig, dt, self.n_sub)
        self._fns: dict[str, Any] = {}
        #: The CasADi functions ``run``, ``intervals`` and ``sensitivities`` (what is
        #: compiled; ``use_compiler=False`` runs them in CasADi's virtual machine).
        self.functions: dict[str, ca.Function] = {}
        #: How each compiled function was made ready (compiled, cached or interpreted).
        self.compile_info: dict[str, CompileInfo] = {}
        self._build(use_compiler)

    # --------------------------------------------------------------- equations
    def _rhs(self, P: ca.SX, cm: ca.SX, f: ca.SX, u: ca.SX, r: Rig) -> ca.SX:
        """Pressure rates at fraction ``f`` of the sample interval, where the openings are
        ``cm[0] x + cm[1] xd + cm[2] v``."""
        xs = [cm[0] * u[i] + cm[1] * u[5 + i] + cm[2] * u[10 + i] for i in range(5)]
        xL, xLd = (1 - f) * u[15] + f * u[16], (1 - f) * u[17] + f * u[18]
        Ps, Pt = (1 - f) * u[19] + f * u[20], (1 - f) * u[21] + f * u[22]
        Qv = programmable_valve_flows(P[0], P[1], Ps, Pt, xs, r.valves, r.dPt)
        Q1, Q2 = chamber_flows(Qv)
        V1, V2 = chamber_volumes(xL, r.cylinder)
        betas = chamber_moduli(P[0], P[1], r.fluid)
        return ca.vertcat(*pressure_rates(Q1, Q2, V1, V2, r.cylinder, betas, xLd))

    def _build(self, use_compiler: bool) -> None:
        lay, n_sub = self.layout, self.n_sub
        P = ca.SX.sym("P", 2)
        u = ca.SX.sym("u", N_IN)
        p = ca.SX.sym("p", lay.size)
        q = ca.SX.sym("q", N_Q)
        r = symbolic_rig(self.rig, lay, p)
        h = q[8]
        gam = 1.0 + 1.0 / math.sqrt(2.0)
        # one ROS2 substep from P over [q[6], q[7]] of the sample interval
        f0 = self._rhs(P, q[0:3], q[6], u, r)
        W = ca.SX.eye(2) - gam * h * ca.jacobian(f0, P)
        k1 = ca.solve(W, f0)
        f1 = self._rhs(P + h * k1, q[3:6], q[7], u, r)
        k2 = ca.solve(W, f1 - 2.0 * k1)
        sub = ca.Function("pv_psub", [P, u, p, q], [P + 1.5 * h * k1 + 0.5 * h * k2])
        # Its sensitivities: z = [P (2), vec(S) (2 x (2 + np))], S = d P / d [P0, p],
        # carried through each substep (the chain rule, as of the whole sample step).
        z = ca.SX.sym("z", 2 + 2 * (2 + lay.size))
        S = ca.reshape(z[2:], 2, 2 + lay.size)
        Pn = sub(z[:2], u, p, q)
        A = ca.jacobian(Pn, z[:2])
        Sn = ca.horzcat(A @ S[:, :2], A @ S[:, 2:] + ca.jacobian(Pn, p))
        ssub = ca.Function("pv_pssub", [z, u, p, q], [ca.vertcat(Pn, ca.vec(Sn))])
        step = per_sample(sub, "pv_pstep", n_sub)
        sstep = per_sample(ssub, "pv_psens", n_sub)
        L = self.L
        run = step.mapaccum("pv_prun", RUN_CHUNK)
        ints = step.mapaccum("pv_pint", L).map(CHUNK)
        sens = sstep.mapaccum("pv_psint", L).map(CHUNK)
        self.functions = {"run": run, "intervals": ints, "sensitivities": sens}
        for name, fn in self.functions.items():
            self._fns[name], self.compile_info[name] = compile_function(
                fn, use_compiler=use_compiler)

    # ---------------------------------------------------------------- evaluation
    def run(self, P0: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Free-run pressures (2, m + 1) from ``P0`` over the inputs ``U`` (N_IN, m)."""
        m = U.shape[1]
        out = np.empty((2, m + 1))
        out[:, 0] = P0
        state = np.asarray(P0, dtype=float)
        fn = self._fns["run"]
        for a in range(0, m, RUN_CHUNK):
            Uc = U[:, a:a + RUN_CHUNK]
            k = Uc.shape[1]
            if k < RUN_CHUNK:
                Uc = np.hstack([Uc, np.repeat(Uc[:, -1:], RUN_CHUNK - k, axis=1)])
            Y = _call(fn, state, Uc, p, self.coef)
            out[:, a + 1:a + 1 + k] = Y[:, :k]
            state = Y[:, k - 1]
        return out

    def _chunks(self, name: str, P0s: np.ndarray, U: np.ndarray, p: np.ndarray
                ) -> np.ndarray:
        L, M = self.L, P0s.shape[1]
        fn = self._fns[name]
        outs = []
        for a in range(0, M, CHUNK):
            k = min(CHUNK, M - a)
            S0 = P0s[:, a:a + k]
            Uc = U[:, a * L:(a + k) * L]
            if k < CHUNK:
                S0 = np.hstack([S0, np.repeat(S0[:, -1:], CHUNK - k, axis=1)])
                Uc = np.hstack([Uc, np.repeat(Uc[:, -L:], CHUNK - k, axis=1)])
            outs.append(_call(fn, S0, Uc, p, self.coef)[:, :k * L])
        return np.hstack(outs)

    def intervals(self, P0s: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Pressures (2, M L) after each step of M intervals of L steps from ``P0s``."""
        return self._chunks("intervals", P0s, U, p)

    def sensitivities(self, P0s: np.ndarray, U: np.ndarray, p: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pressures (M L, 2), d P / d P0 (M L, 2, 2) and d P / d p (M L, 2, np)."""
        n_p = self.layout.size
        z0 = np.vstack([P0s, np.tile(np.concatenate([np.eye(2).ravel("F"),
                                                      np.zeros(2 * n_p)])[:, None],
                                     (1, P0s.shape[1]))])
        Z = self._chunks("sensitivities", z0, U, p)
        Pk = Z[:2].T
        S = Z[2:].T.reshape(-1, 2 + n_p, 2).transpose(0, 2, 1)
        return Pk, S[:, :, :2], S[:, :, 2:]


def _call(fn: Any, *args: Any) -> np.ndarray:
    """First output of a compiled (list of arrays) or CasADi (DM) function as an array."""
    out = fn(*args)
    if isinstance(out, list | tuple):
        out = out[0]
    return np.asarray(out, dtype=float)

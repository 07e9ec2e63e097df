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
  share one library.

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

    Functions (``p``: parameter vector of :class:`Layout`, ``c``: the valve
    coefficients of :func:`valve_coefficients` followed by the substep ``h`` in s):

    * ``run(P0, U, p)``: free run from ``P0`` over the inputs ``U`` (N_IN x m);
    * ``intervals(P0s, U, p)``: every shooting interval of a chunk from its own state;
    * ``sensitivities(P0s, U, p)``: the same plus d P / d P0 and d P / d p.
    """

    def __init__(self, rig: Rig, dt: float, settings: OutputErrorSettings) -> None:
        self.rig = rig
        self.dt = dt
        self.layout = Layout(tuple(tuple(v.opening_grid) for v in rig.valves))
        self.n_sub = n_substeps(dt, settings.substep)
        self.L = max(2, int(round(settings.interval_s / dt)))
        # the substep is an input, not a constant of the generated code: logs' sample times
        # differ in their last bits (the median step of 0.001 s logs), and each would
        # compile its own library
        self.coef = np.append(valve_coefficients(rig, dt, self.n_sub).ravel(),
                              dt / self.n_sub)
        self._fns: dict[str, Any] = {}
        #: How each compiled function was made ready (compiled, cached or interpreted).
        self.compile_info: dict[str, CompileInfo] = {}
        self._build()

    # --------------------------------------------------------------- equations
    def _rhs(self, P: ca.SX, tau: int, u: ca.SX, r: Rig, c: ca.SX) -> ca.SX:
        cm = [c[3 * tau + j] for j in range(3)]
        xs = [cm[0] * u[i] + cm[1] * u[5 + i] + cm[2] * u[10 + i] for i in range(5)]
        f = tau / self.n_sub
        xL, xLd = (1 - f) * u[15] + f * u[16], (1 - f) * u[17] + f * u[18]
        Ps, Pt = (1 - f) * u[19] + f * u[20], (1 - f) * u[21] + f * u[22]
        Qv = programmable_valve_flows(P[0], P[1], Ps, Pt, xs, r.valves, r.dPt)
        Q1, Q2 = chamber_flows(Qv)
        V1, V2 = chamber_volumes(xL, r.cylinder)
        betas = chamber_moduli(P[0], P[1], r.fluid)
        return ca.vertcat(*pressure_rates(Q1, Q2, V1, V2, r.cylinder, betas, xLd))

    def _build(self) -> None:
        lay, n_sub = self.layout, self.n_sub
        P = ca.SX.sym("P", 2)
        u = ca.SX.sym("u", N_IN)
        p = ca.SX.sym("p", lay.size)
        c = ca.SX.sym("c", 3 * (n_sub + 1) + 1)
        r = symbolic_rig(self.rig, lay, p)
        h = c[3 * (n_sub + 1)]
        gam = 1.0 + 1.0 / math.sqrt(2.0)
        Pv = ca.SX.sym("Pv", 2)
        y = P
        for m in range(n_sub):
            f0s = self._rhs(Pv, m, u, r, c)
            fj = ca.Function("fj", [Pv, u, p, c], [f0s, ca.jacobian(f0s, Pv)])
            f0, J = fj(y, u, p, c)
            W = ca.SX.eye(2) - gam * h * J
            k1 = ca.solve(W, f0)
            f1 = ca.Function("f1", [Pv, u, p, c], [self._rhs(Pv, m + 1, u, r, c)])(
                y + h * k1, u, p, c)
            k2 = ca.solve(W, f1 - 2.0 * k1)
            y = y + 1.5 * h * k1 + 0.5 * h * k2
        step = ca.Function("pv_pstep", [P, u, p, c], [y])
        # Sensitivity step: z = [P (2), vec(S) (2 x (2 + np))], S = d P / d [P0, p].
        ns = 2 * (2 + lay.size)
        z = ca.SX.sym("z", 2 + ns)
        S = ca.reshape(z[2:], 2, 2 + lay.size)
        Pn = step(z[:2], u, p, c)
        A = ca.jacobian(Pn, z[:2])
        B = ca.jacobian(Pn, p)
        Sn = ca.horzcat(A @ S[:, :2], A @ S[:, 2:] + B)
        sstep = ca.Function("pv_psens", [z, u, p, c], [ca.vertcat(Pn, ca.vec(Sn))])
        L = self.L
        run = step.mapaccum("pv_prun", RUN_CHUNK)
        ints = step.mapaccum("pv_pint", L).map(CHUNK)
        sens = sstep.mapaccum("pv_psint", L).map(CHUNK)
        for name, fn in (("run", run), ("intervals", ints), ("sensitivities", sens)):
            self._fns[name], self.compile_info[name] = compile_function(fn)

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

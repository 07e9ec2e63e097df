"""Closed-loop simulation engine: one control period as a CasADi function, unrolled
with ``mapaccum``, compiled with the C compiler and cached on disk.

One period: the controller is evaluated at ``t_k`` on the measurements, its commands
are held, and the plant is integrated by RK4 substeps, as many as the step choice asks
for (:mod:`pvtool.sim.stepchoice`: stability and the pressure error of the period, the
period split where a valve opening crosses its deadband) or ``substeps`` equal ones
(``SimConfig(adaptive=False)``). The run is a
sequence of chunks of ``chunk`` periods (one compiled ``mapaccum`` each); after every
chunk the divergence guard checks the states. Every numeric parameter (rig, payload,
gains, the controller's model, the step size) is an input of the compiled function, so
only a change of structure recompiles.

Each period's exogenous column ``W[:, k]`` is ``[t_k, w_k..., mL_k, T_k, s_k]``: the time,
the controller's exogenous inputs (:meth:`~pvtool.control.base.Controller.exogenous`), and
the plant's inputs of :class:`~pvtool.sim.schedule.PlantSchedule`: payload (kg) and
disturbance torque (N m), which replace ``PlantParams.mL`` and ``T0`` in the period, and
the factor ``s_k`` applied to ``qd`` at the period start (a payload picked up). The
controller sees only ``[t_k, w_k...]``.

The functions of a structure (:class:`EngineFunctions`) and its compiled chunk function
are kept for the process's lifetime, shared by the engines of that structure; :func:`clear`
empties those caches.
"""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass

import casadi as ca
import numpy as np

from pvtool.codegen import prebuilt
from pvtool.codegen.compile import CompileInfo, NativeFunction, compile_function
from pvtool.control.base import Controller, ordered_log
from pvtool.model.fluid import without_air
from pvtool.model.pack import flatten, leaves, symbolic
from pvtool.model.plant import PLANT_INPUTS, Plant, PlantParams, with_inputs
from pvtool.sim.chain import repeat_periods
from pvtool.sim.config import SimConfig
from pvtool.sim.guard import check_columns, check_states
from pvtool.sim.loop import compile_loop
from pvtool.sim.results import LogRows, SimRun, assemble_columns
from pvtool.sim.schedule import PlantSchedule
from pvtool.sim.stepchoice import choose, first_index, may_cross
from pvtool.sim.substeps import adaptive_integrator, fixed_integrator, rk4_functions

#: Rows of the plant's part of an exogenous column: :data:`PLANT_INPUTS` and the qd factor.
N_PLANT_ROWS = len(PLANT_INPUTS) + 1

#: CasADi functions built in this process, by structure key (a cache, not parameters).
_BUILT: dict[str, EngineFunctions] = {}
#: Compiled chunk functions of this process, by structure key (a cache, not parameters).
_LOADED: dict[str, tuple[ca.Function, CompileInfo]] = {}


def clear() -> None:
    """Empty this process's caches of built CasADi functions and loaded compiled chunk
    functions.

    Engines created afterwards build their functions again and load (or compile) their
    chunk function again; the on-disk cache of compiled libraries
    (:func:`pvtool.codegen.cache.cache_dir`) is kept, so loading is a cache hit. Engines
    that exist keep the functions they hold. Use it to measure a fresh process's
    preparation time, or to free memory after many structures.
    """
    _BUILT.clear()
    _LOADED.clear()


#: Common subexpression elimination for the SX functions (the ARC's AD terms repeat).
_CSE = {"cse": True}

#: States below this magnitude are set to zero after each period (avoids subnormals).
_TINY = 1e-100


def measurements(xp: ca.SX, plant: Plant) -> ca.SX:
    """Measured signals ``[q, qd, P1, P2, Ps]`` from the plant state (ideal sensors):
    the supply pressure is the pump's (:attr:`~pvtool.model.plant.Plant.i_Pp`)."""
    return ca.vertcat(xp[0:4], xp[plant.i_Pp])


@dataclass(frozen=True)
class EngineFunctions:
    """The CasADi functions of one engine structure (built once per process and
    structure, shared by the engines of that structure).

    Attributes
    ----------
    prep_fn : ``pp -> pd``, plant parameters as the plant uses them (valve tables as
        segments), computed once per chunk
    prepc_fn : ``pc -> pcd``, controller parameters as its step uses them
    ctrl_fn : ``(xp, xc, tw, pcd) -> (u, xc_next, log)``, one controller evaluation on
        the plant state ``xp`` (SX); ``tw = [t, w...]``, ``log`` the controller logs of
        the engine's :attr:`Engine.log_rows`
    ode_fn : ``(xp, u, pd, e) -> dx``, the plant's right-hand side with the plant inputs
        ``e`` (:data:`~pvtool.model.plant.PLANT_INPUTS`: mL, T)
    ode_jac_fn : ``(xp, u, pd, e) -> d dx / d xp``
    sig_fn : ``(xp, u, pd, e) -> [xp, clipped u, signals]``, the logged plant signals
        (those of :attr:`Engine.log_rows`)
    step_fn : ``(xp, xc, tw, h, pd, pcd) -> (xp_next, xc_next, log)``, one control
        period of length ``h`` (s) (MX); ``tw`` is a whole exogenous column (module
        docstring)
    chunk_fn : ``(xp, xc, W, h, pp, pc) -> (xp_end, xc_end, log)``, ``chunk`` periods
        with the parameters prepared once: the function that is compiled
    """

    prep_fn: ca.Function
    prepc_fn: ca.Function
    ctrl_fn: ca.Function
    ode_fn: ca.Function
    ode_jac_fn: ca.Function
    sig_fn: ca.Function
    step_fn: ca.Function
    chunk_fn: ca.Function


@dataclass(frozen=True)
class _PlantFunctions:
    """SX functions of the plant used to build one period: right-hand side, its
    Jacobian, the right-hand side with the load sense held (``ode_fed``), the RK4 substep
    from a given first stage (``rk4_k1``) and a whole one (``substep``), the same with
    the load sense held (``rk4_fed``, ``substep_fed``), the logged signals, the signals
    with the derivative, and those with the step choice (the branch of
    :func:`~pvtool.sim.substeps.adaptive_integrator`), and the choice for a period in
    which an opening crosses a deadband (:func:`~pvtool.sim.stepchoice.choose`)."""

    ode_fn: ca.Function
    ode_jac_fn: ca.Function
    ode_fed: ca.Function
    rk4_k1: ca.Function
    substep: ca.Function
    rk4_fed: ca.Function
    substep_fed: ca.Function
    sig_fn: ca.Function
    sigdx_fn: ca.Function
    start_fn: ca.Function
    split_fn: ca.Function


class Engine:
    """A plant and a controller joined into a compiled closed loop.

    Parameters
    ----------
    plant : plant model (:func:`pvtool.model.plant.make_plant`)
    controller : a :class:`pvtool.control.base.Controller`
    plant_params : template :class:`PlantParams` (its numbers are inputs, not constants)
    config : :class:`SimConfig`
    columns : the frame columns the runs keep (default all, see
        :mod:`pvtool.sim.results`): the engine then computes and logs only the plant
        signals and controller logs among them (:class:`~pvtool.sim.results.LogRows`;
        the plant state always), a separate structure compiled once
    """

    #: How the chunk function was made ready, once :meth:`prepare` ran.
    compile_info: CompileInfo | None

    def __init__(self, plant: Plant, controller: Controller, plant_params: PlantParams,
                 config: SimConfig | None = None,
                 columns: Collection[str] | None = None) -> None:
        if controller.plant_kind != plant.kind:
            raise ValueError(f"controller {controller.name!r} drives a {controller.plant_kind}"
                             f" plant, not a {plant.kind} one")
        self.plant = plant
        self.controller = controller
        self.config = config or SimConfig()
        self.columns = None if columns is None else frozenset(columns)
        #: What the log matrix holds after the state and commands.
        self.log_rows = LogRows.keeping(controller.log_names, columns)
        self._pp_template = plant_params
        # the parameters' names (structure) and the controller's numbers, once per engine
        self._pp_names, self._pp_values = flatten(plant_params)
        pc_names, self._pc = flatten(controller.params)
        #: Whether the plant has entrained air (structure: without it the code has none).
        self._air = bool(plant_params.rig.fluid.alpha0 != 0.0)
        self._key = "|".join([
            plant.kind, "air" if self._air else "no air", controller.structure_key(),
            "/".join(self._pp_names),
            "/".join(pc_names), str(self.config.substeps), str(self.config.chunk),
            str(self.config.compile), str(self.config.adaptive), str(self.config.stability),
            str(self.config.substep_options), str(self.config.loop),
            str(self.config.pressure_tol), str(self.config.refine)]
            + ([] if columns is None else ["/".join(self.log_rows.signals),
                                            "/".join(self.log_rows.controller),
                                            str(self.log_rows.n_sub)]))
        self._functions: EngineFunctions | None = None
        self._exo_rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # a cache
        self._chunk_fn: ca.Function | None = None
        self.compile_info = None

    @property
    def functions(self) -> EngineFunctions:
        """The CasADi functions of this engine's structure (:class:`EngineFunctions`),
        built on first use (an engine whose library is registered in
        :mod:`pvtool.codegen.prebuilt` runs without them) and kept."""
        if self._functions is None:
            if self._key not in _BUILT:
                _BUILT[self._key] = self._build()
            self._functions = _BUILT[self._key]
        return self._functions

    # ---------------------------------------------------------------- construction
    def _build(self) -> EngineFunctions:
        """CasADi functions of this structure: prep, controller, ode (+ Jacobian), signals,
        one period and one chunk."""
        plant, ctrl = self.plant, self.controller
        pp_obj, pp = symbolic(self._pp_template, "pp")
        # Parameters as the plant uses them (valve tables as segments), computed once per
        # chunk by prep_fn rather than in every RK4 stage.
        pd_obj, pd = symbolic(plant.prepare(self._pp_template), "pd")
        if not self._air:  # no entrained air: the constant modulus, no air terms in the code
            pd_obj = without_air(pd_obj)
        prep_fn = ca.Function("pv_prep", [pp], [ca.vertcat(*leaves(plant.prepare(pp_obj)))])
        pc_obj, pc = symbolic(ctrl.params, "pc")
        pcd_obj, pcd = symbolic(ctrl.prepare(ctrl.params), "pcd")
        prepc_fn = ca.Function("pv_prepc", [pc], [ca.vertcat(*leaves(ctrl.prepare(pc_obj)))])
        ctrl_fn = self._controller_function(pcd_obj, pcd)
        pf = self._plant_functions(pd_obj, pd)
        step_fn = self._period_function(ctrl_fn, pf)
        chunk_fn = self._chunk_function(step_fn, prep_fn, prepc_fn)
        return EngineFunctions(prep_fn=prep_fn, prepc_fn=prepc_fn, ctrl_fn=ctrl_fn,
                               ode_fn=pf.ode_fn, ode_jac_fn=pf.ode_jac_fn, sig_fn=pf.sig_fn,
                               step_fn=step_fn, chunk_fn=chunk_fn)

    def _controller_function(self, pcd_obj: object, pcd: ca.SX) -> ca.Function:
        """The controller's step as one SX function ``pv_ctrl(xp, xc, tw, pcd)``."""
        plant, ctrl = self.plant, self.controller
        xp = ca.SX.sym("xp", plant.n_x)
        xc = ca.SX.sym("xc", len(ctrl.state_names))
        tw = ca.SX.sym("tw", 1 + len(ctrl.exo_names))
        t, w = tw[0], tw[1:]
        u, c_next, log = ctrl.step(t, measurements(xp, plant), xc, w, pcd_obj)
        if len(u) != plant.n_u:  # a programming error of the controller
            raise ValueError(f"controller {ctrl.name!r} gives {len(u)} commands, the "
                             f"{plant.kind} plant takes {plant.n_u} "
                             f"({', '.join(plant.command_names)})")
        ordered_log(ctrl, log)  # checks the names
        clog = [log[k] for k in self.log_rows.controller]
        c_next = ca.vertcat(*c_next) if c_next else ca.SX(0, 1)
        clog = ca.vertcat(*clog) if clog else ca.SX(0, 1)
        return ca.Function("pv_ctrl", [xp, xc, tw, pcd], [ca.vertcat(*u), c_next, clog],
                           ["xp", "xc", "tw", "pcd"], ["u", "xc_next", "log"], _CSE)

    def _plant_functions(self, pd_obj: object, pd: ca.SX) -> _PlantFunctions:
        """The plant's right-hand side, RK4 substeps, logged signals and step choice as
        SX functions."""
        plant = self.plant
        xp = ca.SX.sym("xp", plant.n_x)
        uu = ca.SX.sym("u", plant.n_u)
        h = ca.SX.sym("h")
        e = ca.SX.sym("e", len(PLANT_INPUTS))
        pe_obj = with_inputs(pd_obj, e)  # payload and torque of the period, not of pd
        dx = ca.vertcat(*plant.derivative(xp, uu, pe_obj))
        ode_fn = ca.Function("pv_ode", [xp, uu, pd, e], [dx], _CSE)
        ode_jac_fn = ca.Function("pv_ode_jac", [xp, uu, pd, e], [ca.jacobian(dx, xp)])
        # RK4 substeps of length h (substeps.rk4_functions), with the load sense from the
        # openings and with the supply paths' load sense held (fed, for a split period).
        fed = ca.SX.sym("fed", 2)
        ode_fed = ca.Function("pv_odefed", [xp, uu, pd, e, fed],
                              [ca.vertcat(*plant.derivative(xp, uu, pe_obj, fed))], _CSE)
        rk4_k1, substep = rk4_functions(ode_fn, "pv_rk4", _CSE)
        rk4_fed, substep_fed = rk4_functions(ode_fed, "pv_rk4fed", _CSE)
        # Logged signals and the derivative at the period start (shared subexpressions;
        # the derivative is the first RK4 stage of the period).
        sig = plant.signals(xp, uu, pe_obj)
        sig_vec = ca.vertcat(xp, *plant.clip_commands(uu, pe_obj),
                             *[sig[k] for k in self.log_rows.signals])
        sig_fn = ca.Function("pv_sig", [xp, uu, pd, e], [sig_vec], _CSE)
        sigdx_fn = ca.Function("pv_sigdx", [xp, uu, pd, e], [sig_vec, dx], _CSE)
        # With the step choice over the period of length h (sharing them too): the
        # substep count's index for stability and the valve transients, past the counts
        # when an opening crosses a deadband in the period.
        cfg, dyn = self.config, pe_obj.rig.valve_dynamics
        openings = plant.openings(xp, uu, pe_obj)
        i0 = first_index(openings, xp, plant.stiffness_bound(xp, uu, pe_obj, dx, h), dyn, h,
                         cfg)
        index = i0 + len(cfg.substep_options) * may_cross(openings, xp, dyn, h)
        start_fn = ca.Function("pv_start", [xp, uu, pd, e, h], [sig_vec, dx, index], _CSE)
        # The choice for a period with a crossing (stepchoice.choose): its branch of
        # period_integrator (count, split or not), the split time, the load sense.
        mi0 = ca.SX.sym("i0")
        ch = choose(openings, xp, mi0, dyn, h, cfg)
        split_fn = ca.Function("pv_split", [xp, uu, pd, e, h, mi0],
                               [ch.index, ch.t_split, ch.fed_before, ch.fed_after], _CSE)
        return _PlantFunctions(ode_fn, ode_jac_fn, ode_fed, rk4_k1, substep, rk4_fed,
                               substep_fed, sig_fn, sigdx_fn, start_fn, split_fn)

    def _period_function(self, ctrl_fn: ca.Function, pf: _PlantFunctions) -> ca.Function:
        """One control period (MX): the controller, then RK4 substeps with u held, as
        many as the step choice asks for, the period split where an opening crosses a
        deadband (``config.adaptive``, :mod:`pvtool.sim.stepchoice`), or a fixed count."""
        cfg = self.config
        n_x = self.plant.n_x
        n_tw = ctrl_fn.size1_in(2)
        mxp0, mxc = ca.MX.sym("xp", n_x), ca.MX.sym("xc", ctrl_fn.size1_in(1))
        mtw, mh = ca.MX.sym("tw", n_tw + N_PLANT_ROWS), ca.MX.sym("h")
        n_pd, n_e = pf.ode_fn.size1_in(2), len(PLANT_INPUTS)
        mpd, mpc = ca.MX.sym("pd", n_pd), ca.MX.sym("pcd", ctrl_fn.size1_in(3))
        me = mtw[n_tw:n_tw + n_e]
        # a payload picked up at this period's start: qd scaled (angular momentum kept)
        mxp = ca.vertcat(mxp0[0], mxp0[1] * mtw[n_tw + n_e], mxp0[2:])
        mu, mc_next, mclog = ctrl_fn(mxp, mxc, mtw[:n_tw], mpc)
        if cfg.adaptive:
            msig, mk1, index = pf.start_fn(mxp, mu, mpd, me, mh)
            x_next, n_sub = adaptive_integrator(pf, sorted(cfg.substep_options), cfg.refine)(
                index, mxp, mk1, mu, mh, mpd, me)
        else:
            msig, mk1 = pf.sigdx_fn(mxp, mu, mpd, me)
            x_next = fixed_integrator(pf, cfg.substeps)(mxp, mk1, mu, mh, mpd, me)
            n_sub = ca.MX(cfg.substeps)
        x_next = x_next * (ca.fabs(x_next) > _TINY)
        log = ca.vertcat(msig, mclog, *([n_sub] if self.log_rows.n_sub else []))
        return ca.Function("pv_step", [mxp0, mxc, mtw, mh, mpd, mpc], [x_next, mc_next, log],
                           ["xp", "xc", "tw", "h", "pd", "pcd"], ["xp_next", "xc_next", "log"])

    def _chunk_function(self, step_fn: ca.Function, prep_fn: ca.Function,
                        prepc_fn: ca.Function) -> ca.Function:
        """A chunk (MX): prepare the parameters once, then ``config.chunk`` periods
        (:func:`repeat_periods`)."""
        chunk = self.config.chunk
        acc = repeat_periods(step_fn, chunk)
        mxp, mxc = ca.MX.sym("xp", step_fn.size1_in(0)), ca.MX.sym("xc", step_fn.size1_in(1))
        mW, mh = ca.MX.sym("W", step_fn.size1_in(2), chunk), ca.MX.sym("h")
        mpp, mpc0 = ca.MX.sym("pp", prep_fn.size1_in(0)), ca.MX.sym("pc", prepc_fn.size1_in(0))
        res = acc(mxp, mxc, mW, mh, prep_fn(mpp), prepc_fn(mpc0))
        return ca.Function("pv_chunk", [mxp, mxc, mW, mh, mpp, mpc0], res,
                           ["xp", "xc", "W", "h", "pp", "pc"], ["xp_end", "xc_end", "log"])

    @property
    def chunk_function(self) -> NativeFunction | ca.Function | None:
        """The chunk function :meth:`prepare` made ready (None before)."""
        return self._chunk_fn

    def structure_key(self) -> str:
        """Text identifying the generated code: plant, controller, sizes, settings."""
        return self._key

    def prepare(self) -> CompileInfo:
        """Build and compile (or load from the cache) the chunk function.

        Within a process, engines of the same structure share the compiled function;
        a library registered for the structure (:mod:`pvtool.codegen.prebuilt`) is loaded
        without building the CasADi graph.
        """
        if self._chunk_fn is None:
            key, cfg = self._key, self.config
            if key in _LOADED:
                self._chunk_fn, info = _LOADED[key]
                self.compile_info = CompileInfo("loaded", 0.0, info.path)
            else:
                got = prebuilt.load(key) if cfg.compile else None
                if got is None:
                    fns = self.functions
                    got = compile_loop(
                        fns.chunk_fn, fns.step_fn, fns.prep_fn, fns.prepc_fn, cfg.chunk,
                        use_compiler=cfg.compile) if cfg.loop else \
                        compile_function(fns.chunk_fn, use_compiler=cfg.compile)
                _LOADED[key] = got
                self._chunk_fn, self.compile_info = got
        assert self.compile_info is not None
        return self.compile_info

    # ------------------------------------------------------------------------ run
    def _controller_rows(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The times (s) of ``n`` periods and the rows ``[t, w...]`` of ``W``: kept
        (read-only) per engine and ``n``, they depend on nothing else."""
        if n not in self._exo_rows:
            ctrl, t = self.controller, np.arange(n) * self.config.dt
            rows = np.vstack([t[None, :], ctrl.exogenous(t).reshape(len(ctrl.exo_names), n)])
            t.flags.writeable = rows.flags.writeable = False
            self._exo_rows[n] = (t, rows)
        return self._exo_rows[n]

    def exogenous(self, t_end: float, plant_params: PlantParams,
                  schedule: PlantSchedule | None = None, periods: int = 0
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Period start times ``t`` (s) of a run over [0, ``t_end``) and its exogenous
        matrix ``W`` (Fortran order), one column per period (see the module docstring),
        padded to ``periods`` columns by its last one (without a qd jump); without a
        ``schedule`` the payload and torque are ``plant_params.mL`` and ``T0`` throughout."""
        if schedule is None:
            schedule = PlantSchedule.constant(plant_params.mL, plant_params.T0)
        t, rows = self._controller_rows(int(round(t_end / self.config.dt)))
        n, n_c = len(t), len(rows)
        W = np.empty((n_c + N_PLANT_ROWS, max(n, periods)), order="F")
        W[:n_c, :n] = rows
        W[n_c:, :n] = schedule.inputs(t, plant_params.rig.arm)
        if W.shape[1] > n > 0:
            W[:, n:] = W[:, n - 1:n]
            W[-1, n:] = 1.0  # no qd jump in the padding
        return t.copy(), W

    def run(self, x0: np.ndarray, t_end: float, plant_params: PlantParams,
            c0: np.ndarray | None = None, schedule: PlantSchedule | None = None
            ) -> SimRun:
        """Simulate from plant state ``x0`` over [0, ``t_end``) s.

        ``schedule`` gives the plant's payload and disturbance torque per period (default:
        ``plant_params.mL`` and ``T0`` throughout); ``x0`` should match its values at
        t = 0. Returns a :class:`SimRun` whose frame has one row per control period (see
        :mod:`pvtool.sim.results` for the columns; only the engine's ``columns`` of
        them, in their usual order, when it has them). Raises ``NumericalError`` if the
        divergence guard trips.
        """
        first = self._chunk_fn is None
        info = self.prepare()
        if not first:
            info = CompileInfo("loaded", 0.0, info.path)
        names, pp = (self._pp_names, self._pp_values) if plant_params is self._pp_template \
            else flatten(plant_params)  # the template is frozen: its numbers are known
        if names != self._pp_names:
            raise ValueError("plant_params do not have the structure the engine was built for")
        ctrl, cfg = self.controller, self.config
        n_chunks = -(-int(round(t_end / cfg.dt)) // cfg.chunk)
        t, W = self.exogenous(t_end, plant_params, schedule, n_chunks * cfg.chunk)
        n, pc = len(t), self._pc  # each chunk's W is one block: passed without a copy
        xp = np.asarray(x0, dtype=float)
        xc = ctrl.initial_state(xp[:4]) if c0 is None else np.asarray(c0, dtype=float)
        fn = self._chunk_fn
        # the whole log, written in place chunk by chunk (its column blocks are contiguous)
        n_log = fn.shapes_out[2][0] if isinstance(fn, NativeFunction) else fn.size1_out(2)
        L = np.empty((n_log, n_chunks * cfg.chunk), order="F")
        t0 = time.perf_counter()
        for k in range(n_chunks):
            sl = slice(k * cfg.chunk, (k + 1) * cfg.chunk)
            if isinstance(fn, NativeFunction):
                xs, cs, _ = fn(xp, xc, W[:, sl], cfg.dt, pp, pc, out={2: L[:, sl]})
            else:  # CasADi's virtual machine (no C compiler)
                xs, cs, lg = (np.asarray(a) for a in fn(xp, xc, W[:, sl], cfg.dt, pp, pc))
                L[:, sl] = lg
            check_states(L[:, sl.start:min(sl.stop, n)], t[sl], self.plant.state_names)
            xp = xs[:, -1]
            xc = cs[:, -1] if cs.size else xc
        wall = time.perf_counter() - t0
        cols = assemble_columns(t, L[:, :n], self.plant, self.log_rows, plant_params,
                                self.columns)
        check_columns(cols)
        return SimRun(columns=cols, compile=info, wall_time=wall)

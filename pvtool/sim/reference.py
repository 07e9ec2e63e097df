"""Reference path: the same plant equations integrated by ``scipy.integrate.solve_ivp``.

The controller is the same CasADi function the engine compiles, called once per control
period; between periods the plant is integrated with a tight-tolerance implicit/adaptive
method (LSODA or Radau) with the analytic CasADi Jacobian. It is slow and meant for
validating the compiled engine, not for production runs.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.integrate import solve_ivp

from pvtool.codegen.compile import CompileInfo
from pvtool.errors import NumericalError
from pvtool.model.pack import flatten
from pvtool.model.plant import PLANT_INPUTS, PlantParams
from pvtool.sim.engine import Engine
from pvtool.sim.guard import check_states
from pvtool.sim.results import SimRun, assemble_columns
from pvtool.sim.schedule import PlantSchedule


def _atol(names: tuple[str, ...]) -> np.ndarray:
    scale = {"q": 1e-10, "qd": 1e-9, "P1": 1e-3, "P2": 1e-3}
    out = []
    for n in names:
        if n in scale:
            out.append(scale[n])
        elif n.startswith(("E_", "W_")):
            out.append(1e-6)
        elif n.startswith("Vin"):
            out.append(1e-12)
        else:  # valve openings and their rates
            out.append(1e-8)
    return np.array(out)


def simulate_reference(engine: Engine, x0: np.ndarray, t_end: float,
                       plant_params: PlantParams, *, method: str = "LSODA",
                       rtol: float = 1e-9, schedule: PlantSchedule | None = None) -> SimRun:
    """Simulate like :meth:`Engine.run`, integrating the plant with ``solve_ivp``.

    Parameters
    ----------
    engine : the engine whose plant, controller and control period are used
    x0 : initial plant state; t_end : end time (s)
    method : ``LSODA`` or ``Radau``; rtol : relative tolerance
    schedule : the plant's payload and disturbance torque per period, as in
        :meth:`Engine.run` (sampled at each period start and held over the period)
    """
    ctrl, cfg, plant = engine.controller, engine.config, engine.plant
    fns = engine.functions
    t, W = engine.exogenous(t_end, plant_params, schedule)
    n, n_tw = len(t), 1 + len(ctrl.exo_names)
    pd = np.asarray(fns.prep_fn(flatten(plant_params)[1])).ravel()
    pc = np.asarray(fns.prepc_fn(flatten(ctrl.params)[1])).ravel()
    atol = _atol(plant.state_names)
    xp = np.asarray(x0, dtype=float)
    xc = ctrl.initial_state(xp[:4])
    cols = []
    t0 = time.perf_counter()
    for k in range(n):
        e = W[n_tw:n_tw + len(PLANT_INPUTS), k]
        xp = xp.copy()
        xp[1] *= W[n_tw + len(PLANT_INPUTS), k]  # a payload picked up: angular momentum kept
        u, c_next, clog = fns.ctrl_fn(xp, xc, W[:n_tw, k], pc)
        u = np.asarray(u).ravel()
        cols.append(np.concatenate([np.asarray(fns.sig_fn(xp, u, pd, e)).ravel(),
                                    np.asarray(clog).ravel()]))

        def rhs(_t, x, u=u, e=e):
            return np.asarray(fns.ode_fn(x, u, pd, e)).ravel()

        def jac(_t, x, u=u, e=e):
            return np.asarray(fns.ode_jac_fn(x, u, pd, e))

        sol = solve_ivp(rhs, (t[k], t[k] + cfg.dt), xp, method=method, jac=jac, rtol=rtol,
                        atol=atol)
        if not sol.success:
            raise NumericalError(f"reference integrator failed at t = {t[k]:.4f} s: "
                                 f"{sol.message}")
        xp = sol.y[:, -1]
        xc = np.asarray(c_next).ravel() if c_next.numel() else xc
        check_states(xp[:, None], np.array([t[k] + cfg.dt]), plant.state_names)
    wall = time.perf_counter() - t0  # timed like Engine.run: the loop, not the frame
    rows = dataclasses.replace(engine.log_rows, n_sub=False)  # no substeps here
    columns = assemble_columns(t, np.array(cols).T, plant, rows, plant_params, engine.columns)
    return SimRun(columns=columns, compile=CompileInfo("reference", 0.0, None),
                  wall_time=wall)

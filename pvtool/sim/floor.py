"""The energy floor of a move: the least supply energy any command schedule of the valve
could use for the same motion, as an optimal-control problem solved with IPOPT.

Formulation (direct multiple shooting on the plant's own equations,
:meth:`~pvtool.model.plant.Plant.derivative`, so there is one physics):

* commands ``u_k`` piecewise constant over intervals of ``FloorSettings.interval``
  (20 ms), bounded to the valves' command range (v_min..v_max of each cartridge;
  +-v_max for the four-way spool); the plant's pump pressure command is fixed at 0 (the
  floor is defined on the constant supply, which ignores it), so the decision variables
  are the valve commands alone;
* the state, all of :attr:`~pvtool.model.plant.Plant.state_names` (the energy quadratures
  included), is a decision variable at each interval start; within an interval the plant
  is integrated with fixed-step RK4, ``substeps`` steps per engine period ``dt``, and
  continuity ``x_{k+1} = F(x_k, u_k)`` is a constraint;
* path constraint ``|q - q_d(t)| <= tolerance - margin`` at the end of every engine
  period (1 ms), not only at the 20 ms nodes, so the schedule tracks between nodes too;
* initial state: the engine's (:meth:`~pvtool.model.plant.Plant.initial_state`, at rest
  at ``q_d(0)``);
* objective: the supply energy quadrature ``E_supply`` at the end, int (Pp - Pt) Qs dt,
  the same integral every run's ``E_supply`` is. For the constant supply that is
  Ps int Qs dt; :func:`solve_floor` accepts only the constant supply (the load-sensing
  pump's load-sense selection switches on the openings, a non-smooth objective this
  formulation does not handle);
* warm starts (:data:`START_NAMES`): a simulated run of the scenario's controller
  (``offside``), its states at the nodes and its commands averaged over each interval,
  with v3 lifted just above its deadband (a shut valve has no gradient); and the same
  with every raise in regeneration (v3 open, v5 shut), the basin where a raise draws
  only (A1 - A2) x' qd from the supply. IPOPT (limited-memory Hessian) runs from each;
  the floor is the least re-simulated energy among the schedules that track.

The optimum is local, and IPOPT may stop at its iteration limit with a schedule that
tracks: ``E_floor`` is the least energy found for a schedule that tracks, an upper bound
of the true minimum, not a proof of it (``status`` and ``iterations`` say how it ended).
The schedule is re-simulated open loop
(:class:`~pvtool.control.openloop.OpenLoopController`) with the engine on its adaptive
step, and that run's tracking error and energy are reported: the re-simulated run must
track within ``tolerance`` (default 1 mrad) at every engine period.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import pandas as pd

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.control.trajectory import evaluate
from pvtool.errors import InputError
from pvtool.model.plant import QUADRATURES, Plant, PlantParams, make_plant
from pvtool.sim.energy import PhaseEnergy, energy_breakdown
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.floorcode import compiled_interval
from pvtool.sim.results import SimRun
from pvtool.sim.scenario import Scenario, build_controller, has_disturbance, run_scenario

#: Warm starts: ``warm``, the scenario's run (v3 lifted to just above its deadband,
#: :func:`_lift`); ``regeneration``, the same with every raise in regeneration
#: (:func:`regenerative_raise`).
START_NAMES = ("warm", "regeneration")

#: Version of the floor.json layout (``pvtool floor``; read by ``pvtool report --floor``).
FLOOR_FORMAT = 1


@dataclass(frozen=True)
class FloorSettings:
    """Settings of the floor's optimal-control problem.

    ``interval`` command hold (s), a whole number of engine periods; ``substeps`` RK4
    steps per engine period in the problem (4: with 2, IPOPT found on the short move of
    ``tests/sim/test_floor.py`` a schedule that tracked within 0.14 mrad at the problem's
    samples and 13 mrad when the engine re-simulated it, an optimum of the integrator's
    error; at 4 and 8 the re-simulation tracks within the 0.9 mrad the problem keeps);
    ``tolerance`` the tracking bound (rad) the re-simulated run must meet; ``margin``
    (rad) how much tighter the problem's path constraint is (``tolerance - margin``) to
    absorb the difference between the problem's fixed RK4 step and the engine's adaptive
    one; ``max_iter`` and ``tol`` IPOPT's;
    ``lift`` (V) how far above its deadband the warm start puts every cartridge command
    (:func:`_lift`); ``starts`` the warm starts IPOPT runs from (:data:`START_NAMES`);
    ``compiled``: the interval function and its Jacobian as C code compiled once and
    cached across processes (:mod:`pvtool.sim.floorcode`; about a minute the first time
    for a plant and payload, then each iteration several times faster than CasADi's
    virtual machine).
    """

    interval: float = 0.02
    substeps: int = 4
    tolerance: float = 1.0e-3
    margin: float = 1.0e-4
    max_iter: int = 300
    tol: float = 1.0e-6
    lift: float = 0.1
    starts: tuple[str, ...] = START_NAMES
    compiled: bool = True


@dataclass(frozen=True)
class FloorResult:
    """The energy floor of a scenario's move.

    Attributes
    ----------
    E_floor : supply energy (J) of the schedule found, in the problem's discretisation
    E_resim : supply energy (J) of that schedule re-simulated with the engine, counted as
        a run's ``E_supply`` is (:class:`~pvtool.sim.metrics.RunMetrics`)
    E_warm : supply energy (J) of the warm-start run (the scenario's controller)
    start : the warm start of this result (:data:`START_NAMES`)
    phases : energy terms of the re-simulated run, whole run and per phase
    status : IPOPT's return status; ``success`` whether it converged
    iterations : IPOPT iterations
    max_error_nodes : largest |q - q_d| (rad) at the problem's samples (every period)
    max_error_resim : largest |q - q_d| (rad) of the re-simulation, every period
    schedule : the optimal command schedule (V)
    wall_time : seconds spent in IPOPT
    """

    E_floor: float
    E_resim: float
    E_warm: float
    phases: tuple[PhaseEnergy, ...]
    start: str
    status: str
    success: bool
    iterations: int
    max_error_nodes: float
    max_error_resim: float
    schedule: CommandSchedule
    wall_time: float


def state_scales(plant: Plant) -> np.ndarray:
    """Typical magnitude of each state (pressures 1 MPa, valve velocities 1000 V/s,
    energies 1 kJ, volumes 1 L): the problem's variables are the states divided by it."""
    scale = {"P1": 1e6, "P2": 1e6, "Pp": 1e6, "Vin1": 1e-3, "Vin2": 1e-3}
    out = []
    for name in plant.state_names:
        if name in scale:
            out.append(scale[name])
        elif name.startswith(("E_", "W_")):
            out.append(1e3)
        elif name.startswith("xd") or name == "xsd":
            out.append(1e3)
        else:
            out.append(1.0)
    return np.asarray(out)


def core_states(plant: Plant) -> tuple[int, ...]:
    """Indices of the states the problem carries: the dynamic states and ``E_supply``
    (the other quadratures feed nothing back and are left out)."""
    return tuple(i for i, n in enumerate(plant.state_names)
                 if n not in QUADRATURES or n == "E_supply")


def interval_function(plant: Plant, p: PlantParams, dt: float, n_per: int,
                      substeps: int) -> ca.Function:
    """``(x, u) -> (x after the interval, q at the end of each of its n_per periods)``
    on the :func:`core_states` ``x``: ``n_per`` engine periods of ``dt`` (s), each
    ``substeps`` RK4 steps of the plant's derivative with the valve commands ``u`` held
    (the pump pressure command at 0: the constant supply ignores it)."""
    pe = plant.prepare(p)
    core = core_states(plant)
    x = ca.SX.sym("x", len(core))
    u = ca.SX.sym("u", plant.n_v)
    full = [ca.SX(0.0)] * plant.n_x
    for j, i in enumerate(core):
        full[i] = x[j]
    dx = plant.derivative(ca.vertcat(*full), ca.vertcat(u, 0.0), pe)
    ode = ca.Function("floor_ode", [x, u], [ca.vertcat(*[dx[i] for i in core])],
                      {"cse": True})
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = ode(xk, u)
        k2 = ode(xk + h / 2 * k1, u)
        k3 = ode(xk + h / 2 * k2, u)
        k4 = ode(xk + h * k3, u)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    period = ca.Function("floor_period", [x, u], [xk], {"cse": True})
    acc = period.mapaccum("floor_acc", n_per)
    mx, mu = ca.MX.sym("x", len(core)), ca.MX.sym("u", plant.n_v)
    xs = acc(mx, ca.repmat(mu, 1, n_per))
    return ca.Function("floor_interval", [mx, mu], [xs[:, -1], xs[0, :].T])


def _plant_params(sc: Scenario) -> PlantParams:
    """The plant parameters of a scenario whose payload and disturbance are constant."""
    sched = sc.plant_schedule
    if not sched.payload.is_constant or has_disturbance(sched.disturbance):
        raise InputError("floor: needs a constant payload and no disturbance torque")
    if sc.plant_rig.supply.load_sensing:
        raise InputError("floor: the energy floor is defined for the constant supply only")
    return PlantParams(sc.plant_rig, mL=sched.payload.initial, T0=0.0)


def warm_start(frame: pd.DataFrame, plant: Plant, n_per: int, n_int: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Node states (n_x, n_int + 1) and interval valve commands (n_v, n_int) from a run
    frame: the states at the interval starts (valve velocities by differences of the
    openings), the clipped valve commands averaged over each interval."""
    dt = float(frame["t"].iloc[1] - frame["t"].iloc[0])
    cols = {}
    for name in plant.state_names:
        if name in frame:
            cols[name] = frame[name].to_numpy()
        elif name.startswith("xd") or name == "xsd":
            cols[name] = np.gradient(frame["x" + name[2:] if name != "xsd" else "xs"]
                                     .to_numpy(), dt)
    X = np.vstack([cols[n] for n in plant.state_names])
    idx = np.minimum(np.arange(n_int + 1) * n_per, X.shape[1] - 1)
    cmd = ["u"] if plant.kind == "conventional" else [f"v{i}" for i in range(1, 6)]
    U = frame[cmd].to_numpy().T
    pad = n_int * n_per - U.shape[1]
    if pad > 0:
        U = np.hstack([U, np.repeat(U[:, -1:], pad, axis=1)])
    U = U[:, :n_int * n_per].reshape(plant.n_v, n_int, n_per).mean(axis=2)
    return X[:, idx], U


@dataclass(frozen=True)
class _Problem:
    """The NLP of a floor and what is needed to read its solution."""

    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    S: np.ndarray
    n_x: int
    n_int: int
    samples: ca.Function
    q_d: np.ndarray


def _build_problem(plant: Plant, p: PlantParams, x0: np.ndarray, q_d: np.ndarray,
                   settings: FloorSettings, dt: float) -> _Problem:
    """Multiple-shooting NLP (module docstring) for ``len(q_d)`` periods of ``dt`` (s)
    from ``x0``; ``q_d`` the desired angle at each period's end (rad)."""
    n_per = int(round(settings.interval / dt))
    n_int = -(-len(q_d) // n_per)
    core = list(core_states(plant))
    n_x, n_u = len(core), plant.n_v
    S = state_scales(plant)[core]
    F = interval_function(plant, p, dt, n_per, settings.substeps)
    if settings.compiled:
        F = compiled_interval(F)[0]
    F = F.map(n_int)
    w = ca.MX.sym("w", n_x * (n_int + 1) + n_u * n_int)
    Xs = ca.reshape(w[:n_x * (n_int + 1)], n_x, n_int + 1)
    U = ca.reshape(w[n_x * (n_int + 1):], n_u, n_int)
    X = Xs * ca.repmat(ca.DM(S), 1, n_int + 1)
    Xn, Q = F(X[:, :-1], U)
    cont = (Xn - X[:, 1:]) / ca.repmat(ca.DM(S), 1, n_int)
    q = ca.vec(Q)  # period ends in time order
    iE = core.index(plant.state_names.index("E_supply"))
    f = (Xs[iE, -1] - Xs[iE, 0])
    g = ca.vertcat(ca.vec(cont), q)
    bound = settings.tolerance - settings.margin
    qd_full = np.full(n_int * n_per, np.nan)
    qd_full[:len(q_d)] = q_d
    lo = np.where(np.isnan(qd_full), -np.inf, qd_full - bound)
    hi = np.where(np.isnan(qd_full), np.inf, qd_full + bound)
    lbg = np.concatenate([np.zeros(n_x * n_int), lo])
    ubg = np.concatenate([np.zeros(n_x * n_int), hi])
    lo_u, hi_u = _command_bounds(plant, p)
    lbx = np.concatenate([np.full(n_x * (n_int + 1), -np.inf), np.tile(lo_u, n_int)])
    ubx = np.concatenate([np.full(n_x * (n_int + 1), np.inf), np.tile(hi_u, n_int)])
    lbx[:n_x] = ubx[:n_x] = x0[core] / S
    opts = {"ipopt.max_iter": settings.max_iter, "ipopt.tol": settings.tol,
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.hessian_approximation": "limited-memory",
            "ipopt.mu_strategy": "adaptive"}
    solver = ca.nlpsol("floor", "ipopt", {"x": w, "f": f, "g": g}, opts)
    return _Problem(solver, lbx, ubx, lbg, ubg, S, n_x, n_int,
                    ca.Function("floor_q", [w], [q]), q_d)


def _command_bounds(plant: Plant, p: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper command bounds (V) of the plant's valves."""
    rig = p.rig
    if plant.kind == "conventional":
        vmax = rig.conventional.v_max
        return np.array([-vmax]), np.array([vmax])
    return (np.array([v.v_min for v in rig.valves]),
            np.array([v.v_max for v in rig.valves]))


def _lift(U: np.ndarray, plant: Plant, p: PlantParams, lift: float) -> np.ndarray:
    """The cross-port command v3 raised to at least ``lift`` (V) above its deadband: a
    closed valve's flow has no gradient in its command, so IPOPT could never open the
    regeneration path the warm start keeps shut (v3 draws nothing from the supply, so
    the lift costs no supply energy); the four-way spool has no cross-port path."""
    if plant.kind == "conventional" or lift <= 0.0:
        return U
    U = U.copy()
    U[2] = np.maximum(U[2], p.rig.valves[2].deadband + lift)
    return U


def regenerative_raise(U: np.ndarray, qd_d: np.ndarray, p: PlantParams) -> np.ndarray:
    """Interval commands ``U`` with every raising interval (desired velocity ``qd_d`` > 0
    at its start, rad/s) in regeneration: the cross-port valve v3 fully open and the rod
    outlet v5 shut, so the rod chamber's oil feeds the head and the supply delivers only
    (A1 - A2) x' qd; v2 keeps the warm start's opening for IPOPT to adjust."""
    U = U.copy()
    up = qd_d > 0.0
    U[2, up] = p.rig.valves[2].v_max
    U[4, up] = p.rig.valves[4].v_min
    return U


def _schedule(U: np.ndarray, interval: float, dt: float) -> CommandSchedule:
    """The commands of each interval as a schedule, each row starting half an engine
    period before its interval (so the engine's period-start sampling picks it without
    rounding trouble)."""
    t = [0.0] + [k * interval - dt / 2 for k in range(1, U.shape[1])]
    return CommandSchedule(tuple(t), tuple(tuple(float(v) for v in col) for col in U.T))


def resimulate(sc: Scenario, schedule: CommandSchedule, config: SimConfig | None = None
               ) -> SimRun:
    """Run ``schedule`` open loop on the scenario's plant with the engine, from the
    engine's initial state; the frame gets the desired ``q_d`` and ``qd_d`` (so the
    energy terms split into phases)."""
    kind = build_controller(sc).plant_kind
    plant = make_plant(kind)
    p = _plant_params(sc)
    engine = Engine(plant, OpenLoopController(schedule, kind), p, config or SimConfig())
    run = engine.run(plant.initial_state(sc.trajectory.q0, p), sc.trajectory.t_end, p)
    ref = evaluate(sc.trajectory, run.frame["t"].to_numpy())
    run.frame["q_d"], run.frame["qd_d"] = ref.q_d, ref.qd_d
    return run


def _initial_commands(plant: Plant, p: PlantParams, U: np.ndarray, start: str,
                      qd_d: np.ndarray, lift: float) -> np.ndarray:
    """The warm start's interval commands for ``start`` (``warm``: the run's, with v3
    lifted; ``regeneration``: also :func:`regenerative_raise`), within the bounds."""
    U = _lift(U, plant, p, lift)
    if start == "regeneration" and plant.kind == "programmable":
        U = regenerative_raise(U, qd_d, p)
    elif start not in START_NAMES:
        raise InputError(f"floor: unknown start {start!r} (one of {', '.join(START_NAMES)})")
    lo_u, hi_u = _command_bounds(plant, p)
    return np.clip(U, lo_u[:, None], hi_u[:, None])


def _solve_from(sc: Scenario, prob: _Problem, w0: np.ndarray, start: str,
                settings: FloorSettings, config: SimConfig) -> FloorResult:
    """IPOPT from ``w0``, the schedule it finds and its re-simulation."""
    t0 = time.perf_counter()
    sol = prob.solver(x0=w0, lbx=prob.lbx, ubx=prob.ubx, lbg=prob.lbg, ubg=prob.ubg)
    wall = time.perf_counter() - t0
    stats = prob.solver.stats()
    w = np.asarray(sol["x"]).ravel()
    n_u = (len(w) - prob.n_x * (prob.n_int + 1)) // prob.n_int
    U = w[prob.n_x * (prob.n_int + 1):].reshape(prob.n_int, n_u).T
    n = len(prob.q_d)
    q = np.asarray(prob.samples(w)).ravel()[:n]
    sched = _schedule(U, settings.interval, config.dt)
    fr = resimulate(sc, sched, config).frame
    phases = energy_breakdown(fr)
    return FloorResult(
        E_floor=float(sol["f"]) * 1e3, E_resim=phases[0].E_supply, E_warm=0.0,
        phases=phases, start=start, status=str(stats["return_status"]),
        success=bool(stats["success"]), iterations=int(stats["iter_count"]),
        max_error_nodes=float(np.max(np.abs(q - prob.q_d))),
        max_error_resim=float(np.max(np.abs(fr["q"] - fr["q_d"]))),
        schedule=sched, wall_time=wall)


def solve_floor(sc: Scenario, settings: FloorSettings | None = None,
                config: SimConfig | None = None) -> FloorResult:
    """The energy floor of scenario ``sc``'s move on the plant its controller drives
    (formulation in the module docstring), warm-started from a run of ``sc``: IPOPT
    from each of ``settings.starts``, the result of least re-simulated energy among
    those that track within the tolerance (the most accurate one if none does).

    Raises ``InputError`` for a scenario the formulation does not cover (a load-sensing
    supply, a payload or disturbance schedule) or an interval that is not a whole number
    of engine periods.
    """
    settings = settings or FloorSettings()
    config = config or SimConfig()
    dt = config.dt
    n_per = int(round(settings.interval / dt))
    if n_per < 1 or abs(n_per * dt - settings.interval) > 1e-9:
        raise InputError(f"floor: interval {settings.interval} s is not a whole number of "
                         f"engine periods ({dt} s)")
    p = _plant_params(sc)
    warm = run_scenario(sc, config)
    plant = make_plant(build_controller(sc).plant_kind)
    n = len(warm.frame)
    q_d = evaluate(sc.trajectory, (np.arange(n) + 1) * dt).q_d
    prob = _build_problem(plant, p, plant.initial_state(sc.trajectory.q0, p), q_d,
                          settings, dt)
    X0, U0 = warm_start(warm.frame, plant, n_per, prob.n_int)
    X0 = X0[list(core_states(plant))] / prob.S[:, None]
    qd_int = evaluate(sc.trajectory, np.arange(prob.n_int) * settings.interval).qd_d
    results = []
    for start in settings.starts:
        U = _initial_commands(plant, p, U0, start, qd_int, settings.lift)
        w0 = np.concatenate([X0.T.ravel(), U.T.ravel()])
        results.append(_solve_from(sc, prob, w0, start, settings, config))
    best = min(results, key=lambda r: (r.max_error_resim > settings.tolerance,
                                       r.E_resim if r.max_error_resim <= settings.tolerance
                                       else r.max_error_resim))
    return replace(best, E_warm=energy_breakdown(warm.frame)[0].E_supply)

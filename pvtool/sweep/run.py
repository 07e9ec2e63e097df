"""Running a sweep: its runs grouped in tasks (chunks) of a few seconds, on this process,
on local worker processes or on a Dask cluster.

A run is one parameter set of the design on one scenario with one controller. Runs are
numbered scenario by scenario, controller by controller, set by set, and cut into chunks
of ``spec.chunk`` consecutive runs, so that a chunk uses one engine structure: a worker
builds and loads (or compiles) it once, from the shared on-disk compile cache
(:mod:`pvtool.codegen.cache`), and keeps it for the next chunks; the main process, having
built each structure first (:func:`warm_engines`), hands its libraries to workers on
this machine, which then load them without building the CasADi graph
(:mod:`pvtool.codegen.prebuilt`). Workers return metrics only (:class:`RunRow`), never
time series. A run that fails (the divergence guard, any exception) is a row with status
``failed`` and the reason; the sweep goes on.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pvtool.codegen import prebuilt
from pvtool.codegen.prebuilt import LibraryRef
from pvtool.errors import InputError
from pvtool.model.params import Rig
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.metrics import FRAME_COLUMNS, RunMetrics, run_metrics
from pvtool.sim.scenario import Scenario, estimate_bounds_of, run_scenario, scenario_engine
from pvtool.sim.schedule import Schedule
from pvtool.sweep.lifetime import die_with_parent
from pvtool.sweep.plant import checked_plant, payload_of
from pvtool.sweep.spec import SweepScenario, SweepSpec

if TYPE_CHECKING:  # a worker never samples a design: scipy.stats stays unimported there
    from pvtool.sweep.design import Design

#: Metrics of a run kept in the results (fields of :class:`RunMetrics`, SI units): the
#: tracking and energy figures, then the coordination figures of a robustness study
#: (off-side deviation from P0 while tracking, mode switches and short modes, the final
#: hold's supply energy, the estimates' swings between their projection bounds).
METRICS = ("max_abs_z1", "final_abs_z1", "rms_z1", "max_abs_z1_after_switch", "E_supply",
           "E_ls_anticipated", "max_P1", "max_P2", "max_Pp", "energy_balance_error",
           "offside_dev_rms", "offside_dev_max", "n_switches", "n_short_modes",
           "E_supply_final_hold", "estimate_swings")
#: The :data:`METRICS` that are counts (whole numbers; empty where not defined).
COUNT_METRICS = ("n_switches", "n_short_modes", "estimate_swings")
#: Metrics of a run that are text: the estimate of ``estimate_swings`` ("" when none
#: crossed its box, or the controller has no estimates).
TEXT_METRICS = ("estimate_swings_of",)


@dataclass(frozen=True)
class RunPlan:
    """One run: its number, parameter set, scenario index and controller."""

    run: int
    set: int
    scenario: int
    controller: str


@dataclass(frozen=True)
class RunRow:
    """What a worker returns for a run: its number, ``ok`` or ``failed`` and why, the
    :data:`METRICS` (NaN when failed or not defined), the engine time (s) and the
    :data:`TEXT_METRICS` ("" when failed or not defined)."""

    run: int
    status: str
    reason: str
    metrics: tuple[float, ...]
    wall: float
    text: tuple[str, ...] = ("",) * len(TEXT_METRICS)


@dataclass(frozen=True)
class ChunkTask:
    """A task: chunk number, the controller's model, the sweep's scenarios, the runs with
    their parameter sets (name -> value), the engine settings and the compiled engines'
    libraries to load (:mod:`pvtool.codegen.prebuilt`)."""

    index: int
    model: Rig
    scenarios: tuple[SweepScenario, ...]
    runs: tuple[RunPlan, ...]
    values: tuple[dict[str, float], ...]
    config: SimConfig | None = None
    libraries: tuple[LibraryRef, ...] = ()


@dataclass(frozen=True)
class ChunkResult:
    """A finished task: chunk number, its rows and the time it took on its worker (s)."""

    index: int
    rows: tuple[RunRow, ...]
    seconds: float


def plan_runs(spec: SweepSpec, design: Design) -> tuple[RunPlan, ...]:
    """Every run of the sweep in run-number order (module docstring)."""
    out = []
    for si, sc in enumerate(spec.scenarios):
        for ctrl in sc.controllers:
            for k in range(design.n_sets):
                out.append(RunPlan(len(out), k, si, ctrl))
    return tuple(out)


def make_tasks(spec: SweepSpec, design: Design, model: Rig,
               config: SimConfig | None = None) -> tuple[ChunkTask, ...]:
    """The sweep's runs cut into chunks of ``spec.chunk`` runs (a chunk never spans two
    controllers or scenarios, so each uses one engine structure)."""
    tasks: list[ChunkTask] = []
    runs = plan_runs(spec, design)
    group: list[RunPlan] = []

    def flush() -> None:
        if group:
            tasks.append(ChunkTask(len(tasks), model, spec.scenarios, tuple(group),
                                   tuple(design.set_values(r.set) for r in group), config))
            group.clear()

    for r in runs:
        if group and (len(group) >= spec.chunk or (group[-1].scenario, group[-1].controller)
                      != (r.scenario, r.controller)):
            flush()
        group.append(r)
    flush()
    return tuple(tasks)


def run_scenario_of(model: Rig, sc: SweepScenario, controller: str,
                    values: dict[str, float]) -> Scenario:
    """The :class:`~pvtool.sim.scenario.Scenario` of one run: the model for the
    controller, the perturbed plant (checked: an ``InputError`` for a sample that makes
    an unphysical one, :func:`~pvtool.sweep.plant.checked_plant`), the sample's payload
    (kg) if it has one."""
    plant = checked_plant(model, values)
    mL = payload_of(values)
    payload = sc.payload if mL is None else Schedule.constant(mL, "step")
    return Scenario(model=model, trajectory=sc.trajectory, payload=payload,
                    controller=controller, plant=plant,
                    disturbance=sc.disturbance, supply=sc.supply)


def _metric_values(m: RunMetrics) -> tuple[float, ...]:
    return tuple(float("nan") if getattr(m, k) is None else float(getattr(m, k))
                 for k in METRICS)


def _metric_text(m: RunMetrics) -> tuple[str, ...]:
    return tuple(getattr(m, k) or "" for k in TEXT_METRICS)


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return f"{type(err).__name__}: {text}"[:300]


def run_chunk(task: ChunkTask) -> ChunkResult:
    """Run a task's runs one after the other (what a worker executes); a failing run
    becomes a ``failed`` row with its reason."""
    t0 = time.perf_counter()
    prebuilt.register(task.libraries)
    rows = []
    nan = (float("nan"),) * len(METRICS)
    engines: dict[tuple[int, str], Engine] = {}  # one per controller side, made once
    bounds: dict[tuple[int, str], dict[str, tuple[float, float]]] = {}  # the same side's
    for plan, values in zip(task.runs, task.values, strict=True):
        try:
            sc = run_scenario_of(task.model, task.scenarios[plan.scenario], plan.controller,
                                 values)
            side = (plan.scenario, plan.controller)
            if side not in engines:
                engines[side] = scenario_engine(sc, task.config, FRAME_COLUMNS)
                bounds[side] = estimate_bounds_of(sc)
            run = run_scenario(sc, engine=engines[side])
            m = run_metrics(run.columns, phases=False, bounds=bounds[side])  # no phase kept
            rows.append(RunRow(plan.run, "ok", "", _metric_values(m), run.wall_time,
                               _metric_text(m)))
        except Exception as err:  # recorded, never stops the sweep
            rows.append(RunRow(plan.run, "failed", _one_line(err), nan, 0.0))
    return ChunkResult(task.index, tuple(rows), time.perf_counter() - t0)


def warm_engines(tasks: Iterable[ChunkTask]) -> tuple[LibraryRef, ...]:
    """Build and compile (or load) the engine of every structure the tasks use, once,
    in this process, so that local workers load the compiled library from the cache
    instead of compiling it side by side; return the libraries (for
    :attr:`ChunkTask.libraries`)."""
    seen: set[tuple[int, str]] = set()
    refs: list[LibraryRef] = []
    for t in tasks:
        first = t.runs[0]
        if (first.scenario, first.controller) in seen:
            continue
        sc = _first_valid(t)
        if sc is None:  # no sample of the task makes a valid plant: none is run
            continue
        seen.add((first.scenario, first.controller))
        eng = scenario_engine(sc, t.config, FRAME_COLUMNS)
        info = eng.prepare()
        ref = prebuilt.library_ref(eng.structure_key(), eng.chunk_function, info)
        if ref is not None:
            refs.append(ref)
    return tuple(refs)


def _first_valid(task: ChunkTask) -> Scenario | None:
    """The scenario of the task's first run whose sample makes a valid plant, if any."""
    first = task.runs[0]
    for values in task.values:
        try:
            return run_scenario_of(task.model, task.scenarios[first.scenario],
                                   first.controller, values)
        except InputError:
            continue
    return None


#: ``executor(tasks)``: yields each task's result as it finishes (any order). An executor
#: with workers to start is a :class:`StartingExecutor`, whose ``started()`` starts them
#: ahead of the call (:func:`started`).
Executor = Callable[[tuple[ChunkTask, ...]], Iterator[ChunkResult]]


def started(executor: Executor, tasks: int | None = None) -> AbstractContextManager:
    """``executor.started(tasks)`` if it can start its workers ahead of its first call (a
    :class:`StartingExecutor`; no more workers than ``tasks``), else a context that does
    nothing."""
    if isinstance(executor, StartingExecutor):
        return executor.started(tasks)
    return nullcontext()


def inline_executor(tasks: tuple[ChunkTask, ...]) -> Iterator[ChunkResult]:
    """Run the tasks in this process, in order."""
    for t in tasks:
        yield run_chunk(t)


def _ready() -> None:
    """A worker's first task: nothing; unpickling it imports this module."""


class StartingExecutor:
    """An executor whose workers can start ahead of its call: a subclass gives
    ``started(tasks)`` (a context manager: start the workers, at most one per task when
    ``tasks`` is given, stop them on leaving), the property ``running`` (true within it)
    and ``_results(tasks)``; a call outside ``started()`` starts and stops the workers
    itself."""

    running: bool

    def started(self, tasks: int | None = None) -> AbstractContextManager:
        raise NotImplementedError

    def _results(self, tasks: tuple[ChunkTask, ...]) -> Iterator[ChunkResult]:
        raise NotImplementedError

    def __call__(self, tasks: tuple[ChunkTask, ...]) -> Iterator[ChunkResult]:
        if self.running:
            yield from self._results(tasks)
        else:
            with self.started(len(tasks)):
                yield from self._results(tasks)


class ProcessExecutor(StartingExecutor):
    """Run the tasks on ``workers`` local processes, spawned, each keeping its engines for
    its next tasks.

    Within :meth:`started` the processes start ahead of the call: each spawns and imports
    pvtool (about 1 s) while this process warms the engines (:func:`warm_engines`), and
    the call uses them; without it the call starts and stops its own. No more processes
    start than there are tasks, and each ends with this process however it ends
    (:func:`pvtool.sweep.lifetime.die_with_parent`; SIGKILL included). An interrupt
    (SIGINT, SIGTERM) stops them at once instead of waiting for their chunks, whose
    results would be written nowhere.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool = None

    @contextmanager
    def started(self, tasks: int | None = None) -> Iterator[None]:
        """Start the worker processes now (at most ``tasks``); stop them on leaving."""
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        n = self.workers if tasks is None else max(1, min(self.workers, tasks))
        pool = ProcessPoolExecutor(max_workers=n,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=die_with_parent, initargs=(os.getpid(),))
        interrupted = False
        try:
            for _ in range(n):  # one process is spawned per task waiting
                pool.submit(_ready)
            self._pool = pool
            yield
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            self._pool = None
            if interrupted:
                _stop_workers(pool)
            pool.shutdown(wait=True, cancel_futures=True)

    @property
    def running(self) -> bool:
        return self._pool is not None

    def _results(self, tasks: tuple[ChunkTask, ...]) -> Iterator[ChunkResult]:
        from concurrent.futures import as_completed

        futures = [self._pool.submit(run_chunk, t) for t in tasks]
        try:
            for f in as_completed(futures):
                yield f.result()
        finally:
            for f in futures:
                f.cancel()


def _stop_workers(pool) -> None:
    """Terminate the worker processes of a ``ProcessPoolExecutor`` (the pool keeps them
    in ``_processes``; its ``shutdown`` would wait for their chunks)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        proc.terminate()


def process_executor(workers: int) -> Executor:
    """Run the tasks on ``workers`` local processes (:class:`ProcessExecutor`); one
    worker runs them in this process."""
    if workers <= 1:
        return inline_executor
    return ProcessExecutor(workers)

"""The paper's scenario matrix: trajectories x payloads x controllers, plus further
scenarios (:class:`MatrixCase`, e.g. :data:`OVERRUNNING_CASE`), one CSV per run.

``run_matrix`` writes ``DIR/{label}.csv`` (the run frame of :mod:`pvtool.sim.results`
plus ``mode_name``; labels of :mod:`pvtool.sim.scenario`, ``slow_25kg_offside``) and
``DIR/metrics.json``::

    {"pvtool_version": str,
     "model": {"path": str, "sha256": str}, "plant": {...} or null,
     "runs": [{"label", "file", "scenario", "name", "trajectory", "payload_kg", "payload",
               "disturbance", "supply", "controller", "metrics": run_metrics(frame)}]}

``scenario`` is the label without the controller, ``name`` what the scenario shows (""
for the paper's), ``payload_kg`` the payload at t = 0 (kg), ``payload`` the payload
schedule (kg @ s) and ``disturbance`` the disturbance torque schedule (N m @ s) in the
text form of :mod:`pvtool.sim.schedule` (``"25"``, ``"0@0,25@4.8"``), ``supply`` the
supply model of the run (``constant`` or ``load-sensing``: every scenario runs on each
supply of :attr:`MatrixSpec.supplies`).

Nothing in it depends on the machine or the clock: the same inputs give the same bytes.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from pvtool import __version__
from pvtool.control.gainsfile import settings_record
from pvtool.control.registry import matrix_controllers
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import TrajectorySpec
from pvtool.fileio import atomic_path, file_sha256, output_set
from pvtool.model.params import Rig
from pvtool.sim.engine import SimConfig
from pvtool.sim.metrics import RunMetrics, mode_names, run_metrics
from pvtool.sim.results import write_frame_csv
from pvtool.sim.scenario import Scenario, estimate_bounds_of, run_scenario
from pvtool.sim.schedule import Schedule

#: Controllers of the paper's matrix, in report order (from the controller registry).
MATRIX_CONTROLLERS = matrix_controllers()
#: Payloads of the paper's matrix, kg.
MATRIX_PAYLOADS = (0.0, 25.0)
#: Supplies every scenario of the matrix runs on: the paper's constant supply and a
#: load-sensing pump.
MATRIX_SUPPLIES = ("constant", "load-sensing")
#: Threads writing run CSVs beside the simulation (formatting is the slower of the two).
CSV_WRITERS = 2


@dataclass(frozen=True)
class MatrixCase:
    """A scenario of the matrix, run for each controller: trajectory, payload (kg,
    ``step``) and disturbance torque (N m, ``linear``) schedules, and ``name``, what it
    shows (in its label and the report's title; "" for the paper's scenarios)."""

    trajectory: TrajectorySpec
    payload: Schedule = Schedule.constant(0.0, "step")
    disturbance: Schedule = Schedule.constant(0.0, "linear")
    name: str = ""


#: Disturbance torque of the overrunning-load scenario (N m, positive raising the boom):
#: 1000 N m, beyond the boom's gravity torque Gc0 cos q = 590-600 N m over the slow move
#: (Gc0 = 603 N m), in the middle of the raise (ramps 1-2 s up, 3-4 s down; the raise is
#: 0.5-4.65 s) and of the lowering (5.5-6.5 s up, 7.5-8.5 s down; the lowering is
#: 5-9.15 s). At the plateau P_Lda is about -1.7 kN, six times the 300 N band of the mode
#: logic, so the working side changes to the rod chamber (T1 -> T2 -> T1 while raising,
#: T3/T4 -> T5 -> T3/T4 while lowering); the holds see no torque.
OVERRUNNING_TORQUE = Schedule((0.0, 1.0, 2.0, 3.0, 4.0, 5.5, 6.5, 7.5, 8.5),
                              (0.0, 0.0, 1000.0, 1000.0, 0.0, 0.0, 1000.0, 1000.0, 0.0),
                              "linear")
#: Name of the overrunning-load scenario (label ``slow_0kg_overrunning-load_...``).
OVERRUNNING_NAME = "overrunning load"


def overrunning_case(trajectory: TrajectorySpec) -> MatrixCase:
    """The overrunning-load scenario on ``trajectory`` (meant for the slow preset, whose
    times :data:`OVERRUNNING_TORQUE` follows), no payload."""
    return MatrixCase(trajectory, disturbance=OVERRUNNING_TORQUE, name=OVERRUNNING_NAME)


@dataclass(frozen=True)
class MatrixSpec:
    """What a matrix runs: the controller's model (and the file it came from), the
    simulated plant when it differs (and its file), the trajectories x payloads (kg)
    and the further ``cases``, each for every controller, and the engine settings."""

    model: Rig
    trajectories: tuple[TrajectorySpec, ...]
    model_path: Path | None = None
    plant: Rig | None = None
    plant_path: Path | None = None
    payloads: tuple[float, ...] = MATRIX_PAYLOADS
    controllers: tuple[str, ...] = MATRIX_CONTROLLERS
    config: SimConfig | None = None
    cases: tuple[MatrixCase, ...] = ()
    settings: ControllerSettings | None = None
    settings_path: Path | None = None
    supplies: tuple[str, ...] = MATRIX_SUPPLIES

    def all_cases(self) -> tuple[MatrixCase, ...]:
        """Every trajectory with every payload, then :attr:`cases`."""
        grid = tuple(MatrixCase(traj, Schedule.constant(float(mL), "step"))
                     for traj in self.trajectories for mL in self.payloads)
        return grid + self.cases


@dataclass(frozen=True)
class MatrixRun:
    """One run of the matrix: its label (the CSV's stem), file name, scenario and
    metrics (fields as in metrics.json, see the module docstring)."""

    label: str
    file: str
    trajectory: str
    payload_kg: float
    controller: str
    metrics: RunMetrics
    scenario: str = ""
    name: str = ""
    payload: str = "0"
    disturbance: str = "0"
    supply: str = "constant"

    def to_dict(self) -> dict:
        """The run's entry in metrics.json."""
        return {"label": self.label, "file": self.file, "scenario": self.scenario,
                "name": self.name, "trajectory": self.trajectory,
                "payload_kg": self.payload_kg, "payload": self.payload,
                "disturbance": self.disturbance, "supply": self.supply,
                "controller": self.controller, "metrics": self.metrics.to_dict()}


@dataclass(frozen=True)
class MatrixResult:
    """Where the matrix went, its runs, the metrics.json document and the time spent
    in the engine (s)."""

    out_dir: Path
    runs: tuple[MatrixRun, ...]
    document: dict
    wall_time: float


def with_mode_names(frame):
    """A copy of a run frame with ``mode_name`` added when it has ``mode`` (as run CSVs
    have it)."""
    frame = frame.copy()
    if "mode" in frame:
        frame["mode_name"] = mode_names(frame)
    return frame


def _write_csv(frame, path: Path) -> None:
    write_frame_csv(with_mode_names(frame), path)


def write_run_csv(frame, path: Path, comments: tuple[str, ...] = (), *,
                  force: bool = True) -> None:
    """Write a run frame (plus ``mode_name`` when it has ``mode``) with ``comments`` as
    ``# `` lines before the header, atomically (:func:`run_matrix` stages its CSVs with
    its other outputs instead)."""
    frame = with_mode_names(frame)
    with atomic_path(path, force=force) as tmp:
        write_frame_csv(frame, tmp, comments)


def matrix_scenarios(spec: MatrixSpec) -> list[Scenario]:
    """The runs of ``spec``: every case of :meth:`MatrixSpec.all_cases` on every supply
    for every controller. Two with the same label are refused (``ValueError``)."""
    scenarios = [Scenario(model=spec.model, trajectory=case.trajectory, payload=case.payload,
                          controller=name, plant=spec.plant, disturbance=case.disturbance,
                          name=case.name, settings=spec.settings, supply=supply)
                 for case in spec.all_cases() for supply in spec.supplies
                 for name in spec.controllers]
    labels = [sc.label for sc in scenarios]
    if len(set(labels)) < len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise ValueError(f"matrix scenarios share the label {dup!r}")
    return scenarios


def matrix_files(spec: MatrixSpec, out_dir: Path) -> list[Path]:
    """The files :func:`run_matrix` writes into ``out_dir``: a CSV per run, then
    metrics.json."""
    return [out_dir / f"{sc.label}.csv" for sc in matrix_scenarios(spec)] \
        + [out_dir / "metrics.json"]


def run_matrix(spec: MatrixSpec, out_dir: Path,
               progress: Callable[[str], None] | None = None) -> MatrixResult:
    """Run every scenario of ``spec`` (:func:`matrix_scenarios`); write the CSVs and
    metrics.json into ``out_dir``, all renamed onto their names at the end (none if a
    run fails); ``progress(label)`` after each run. The runs' CSVs are written on
    :data:`CSV_WRITERS` threads while the next runs simulate (both release the GIL in
    compiled code)."""
    out_dir = Path(out_dir)
    scenarios = matrix_scenarios(spec)
    runs = []
    total = 0.0
    with output_set() as outs, ThreadPoolExecutor(CSV_WRITERS, "pvtool-csv") as writer:
        writing: deque[Future] = deque()
        for sc in scenarios:
            run = run_scenario(sc, spec.config)
            total += run.wall_time
            fname = f"{sc.label}.csv"
            while len(writing) >= CSV_WRITERS:
                writing.popleft().result()  # a frame per writer at a time (memory)
            writing.append(writer.submit(_write_csv, run.frame, outs.stage(out_dir / fname)))
            runs.append(MatrixRun(label=sc.label, file=fname, trajectory=sc.trajectory.name,
                                  payload_kg=sc.payload_schedule.initial,
                                  controller=sc.controller,
                                  metrics=run_metrics(run.columns,
                                                      bounds=estimate_bounds_of(sc)),
                                  scenario=sc.key, name=sc.name,
                                  payload=sc.payload_schedule.text,
                                  disturbance=sc.disturbance_schedule.text,
                                  supply=sc.supply_model))
            if progress:
                progress(sc.label)
        while writing:
            writing.popleft().result()
        doc = {
            "pvtool_version": __version__,
            "model": _file_info(spec.model_path),
            "plant": _file_info(spec.plant_path) if spec.plant_path else None,
            "runs": [r.to_dict() for r in runs],
            "settings": settings_record(spec.settings or ControllerSettings()),
            "gains": _file_info(spec.settings_path),
        }
        outs.stage(out_dir / "metrics.json").write_text(
            json.dumps(doc, indent=1, sort_keys=True), encoding="utf-8")
    return MatrixResult(out_dir, tuple(runs), doc, total)


def _file_info(path: Path | None) -> dict | None:
    if path is None:
        return None
    return {"path": str(path), "sha256": file_sha256(Path(path))}

"""The paper's scenario matrix: trajectories x payloads x controllers, one CSV per run.

``run_matrix`` writes ``DIR/{trajectory}_{payload}kg_{controller}.csv`` (the run frame of
:mod:`pvtool.sim.results` plus ``mode_name``) and ``DIR/metrics.json``::

    {"pvtool_version": str,
     "model": {"path": str, "sha256": str}, "plant": {...} or null,
     "runs": [{"label", "file", "trajectory", "payload_kg", "controller",
               "metrics": run_metrics(frame)}]}

Nothing in it depends on the machine or the clock: the same inputs give the same bytes.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtool import __version__
from pvtool.control.registry import matrix_controllers
from pvtool.control.trajectory import TrajectorySpec
from pvtool.fileio import atomic_path, write_text_atomic
from pvtool.model.params import Rig
from pvtool.sim.engine import SimConfig
from pvtool.sim.metrics import MODE_NAMES, RunMetrics, run_metrics
from pvtool.sim.results import write_frame_csv
from pvtool.sim.scenario import Scenario, run_scenario

#: Controllers of the paper's matrix, in report order (from the controller registry).
MATRIX_CONTROLLERS = matrix_controllers()
#: Payloads of the paper's matrix, kg.
MATRIX_PAYLOADS = (0.0, 25.0)


@dataclass(frozen=True)
class MatrixSpec:
    """What a matrix runs: the controller's model (and the file it came from), the
    simulated plant when it differs (and its file), the trajectories, payloads (kg) and
    controllers, and the engine settings."""

    model: Rig
    trajectories: tuple[TrajectorySpec, ...]
    model_path: Path | None = None
    plant: Rig | None = None
    plant_path: Path | None = None
    payloads: tuple[float, ...] = MATRIX_PAYLOADS
    controllers: tuple[str, ...] = MATRIX_CONTROLLERS
    config: SimConfig | None = None


@dataclass(frozen=True)
class MatrixRun:
    """One run of the matrix: its label (the CSV's stem), file name, scenario and
    metrics."""

    label: str
    file: str
    trajectory: str
    payload_kg: float
    controller: str
    metrics: RunMetrics

    def to_dict(self) -> dict:
        """The run's entry in metrics.json."""
        return {"label": self.label, "file": self.file, "trajectory": self.trajectory,
                "payload_kg": self.payload_kg, "controller": self.controller,
                "metrics": self.metrics.to_dict()}


@dataclass(frozen=True)
class MatrixResult:
    """Where the matrix went, its runs, the metrics.json document and the time spent
    in the engine (s)."""

    out_dir: Path
    runs: tuple[MatrixRun, ...]
    document: dict
    wall_time: float


def file_sha256(path: Path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_run_csv(frame, path: Path) -> None:
    """Write a run frame (plus ``mode_name`` when it has ``mode``) atomically."""
    frame = frame.copy()
    if "mode" in frame:
        ids = np.clip(np.rint(frame["mode"].to_numpy()).astype(int), 1, len(MODE_NAMES))
        frame["mode_name"] = np.asarray(MODE_NAMES)[ids - 1]
    with atomic_path(path) as tmp:
        write_frame_csv(frame, tmp)


def run_matrix(spec: MatrixSpec, out_dir: Path,
               progress: Callable[[str], None] | None = None) -> MatrixResult:
    """Run every (trajectory, payload, controller) of ``spec``; write the CSVs and
    metrics.json into ``out_dir``; ``progress(label)`` after each run."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    total = 0.0
    for traj in spec.trajectories:
        for mL in spec.payloads:
            for name in spec.controllers:
                sc = Scenario(model=spec.model, trajectory=traj, payload=float(mL),
                              controller=name, plant=spec.plant)
                run = run_scenario(sc, spec.config)
                total += run.wall_time
                fname = f"{sc.label}.csv"
                write_run_csv(run.frame, out_dir / fname)
                runs.append(MatrixRun(label=sc.label, file=fname, trajectory=traj.name,
                                      payload_kg=float(mL), controller=name,
                                      metrics=run_metrics(run.frame)))
                if progress:
                    progress(sc.label)
    doc = {
        "pvtool_version": __version__,
        "model": _file_info(spec.model_path),
        "plant": _file_info(spec.plant_path) if spec.plant_path else None,
        "runs": [r.to_dict() for r in runs],
    }
    write_text_atomic(out_dir / "metrics.json", json.dumps(doc, indent=1, sort_keys=True))
    return MatrixResult(out_dir, tuple(runs), doc, total)


def _file_info(path: Path | None) -> dict | None:
    if path is None:
        return None
    return {"path": str(path), "sha256": file_sha256(Path(path))}

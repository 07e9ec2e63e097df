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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtool import __version__
from pvtool.control.trajectory import TrajectorySpec
from pvtool.control.variants import ARC_CONTROLLERS
from pvtool.fileio import atomic_path, write_text_atomic
from pvtool.model.params import Rig
from pvtool.sim.engine import SimConfig
from pvtool.sim.metrics import MODE_NAMES, run_metrics
from pvtool.sim.results import write_frame_csv
from pvtool.sim.scenario import Scenario, run_scenario

MATRIX_CONTROLLERS = ARC_CONTROLLERS
MATRIX_PAYLOADS = (0.0, 25.0)


@dataclass(frozen=True)
class MatrixResult:
    """Where the matrix went and its metrics document."""

    out_dir: Path
    metrics: dict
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


def run_matrix(model: Rig, trajectories: Sequence[TrajectorySpec], out_dir: Path, *,
               model_path: Path | None = None, plant: Rig | None = None,
               plant_path: Path | None = None,
               payloads: Sequence[float] = MATRIX_PAYLOADS,
               controllers: Sequence[str] = MATRIX_CONTROLLERS,
               progress: Callable[[str], None] | None = None,
               config: SimConfig | None = None) -> MatrixResult:
    """Run every (trajectory, payload, controller) and write the CSVs and metrics.json."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    total = 0.0
    for traj in trajectories:
        for mL in payloads:
            for name in controllers:
                sc = Scenario(model=model, trajectory=traj, payload=float(mL), controller=name,
                              plant=plant)
                run = run_scenario(sc, config)
                total += run.wall_time
                fname = f"{sc.label}.csv"
                write_run_csv(run.frame, out_dir / fname)
                runs.append({"label": sc.label, "file": fname, "trajectory": traj.name,
                             "payload_kg": float(mL), "controller": name,
                             "metrics": run_metrics(run.frame)})
                if progress:
                    progress(sc.label)
    doc = {
        "pvtool_version": __version__,
        "model": _file_info(model_path),
        "plant": _file_info(plant_path) if plant_path else None,
        "runs": runs,
    }
    write_text_atomic(out_dir / "metrics.json", json.dumps(doc, indent=1, sort_keys=True))
    return MatrixResult(out_dir, doc, total)


def _file_info(path: Path | None) -> dict | None:
    if path is None:
        return None
    return {"path": str(path), "sha256": file_sha256(Path(path))}

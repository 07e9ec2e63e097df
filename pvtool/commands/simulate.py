"""``pvtool simulate``: one closed-loop run to a CSV, or the paper's scenario matrix to a
folder of CSVs and metrics.json."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pvtool.commands import Output
from pvtool.control.registry import controller_names
from pvtool.control.trajectory import get_trajectory
from pvtool.errors import InputError
from pvtool.fileio import check_outputs
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig
from pvtool.progress import ProgressFactory, silent
from pvtool.sim.engine import SimConfig
from pvtool.sim.matrix import (
    MatrixResult,
    MatrixSpec,
    run_matrix,
    write_run_csv,
)
from pvtool.sim.metrics import run_metrics, summary_line
from pvtool.sim.scenario import Scenario, run_scenario

#: Trajectories of the paper's matrix.
MATRIX_TRAJECTORIES = ("slow", "fast")


@dataclass(frozen=True)
class SimulateOptions:
    """Inputs of ``pvtool simulate``: the controller's model (and the plant unless
    ``plant`` is given), the output CSV (or folder with ``matrix``), the trajectory preset
    or TOML, the payload (kg, unknown to the controller), the controller, the RK4
    substeps per period (``"auto"`` or a number) and whether to replace outputs."""

    model: Path
    out: Path
    trajectory: str = "slow"
    payload: float = 0.0
    controller: str = "offside"
    plant: Path | None = None
    matrix: bool = False
    substeps: str = "auto"
    force: bool = False


def sim_config(substeps: str) -> SimConfig:
    """Engine settings from the ``--substeps`` text: ``auto`` (chosen per period from the
    plant's stiffness bound) or a whole number 1..1000 (fixed)."""
    if substeps == "auto":
        return SimConfig()
    try:
        n = int(substeps)
    except ValueError:
        n = 0
    if n < 1 or n > 1000:
        raise InputError(f"--substeps {substeps}: use 'auto' or a whole number 1..1000")
    return SimConfig(adaptive=False, substeps=n)


def run_simulate(opts: SimulateOptions, progress: ProgressFactory = silent) -> Output:
    """Run ``opts`` (one run or the matrix); return the text to print."""
    if opts.payload < 0:
        raise InputError(f"--payload {opts.payload}: must be >= 0 kg")
    if opts.controller not in controller_names():
        raise InputError(f"--controller {opts.controller}: choose one of "
                         f"{', '.join(controller_names())}")
    config = sim_config(opts.substeps)
    model_rig = load_rig(opts.model)
    plant_rig = load_rig(opts.plant) if opts.plant else None
    if opts.matrix:
        res = run_paper_matrix(model_rig, opts.model, opts.out, opts.force, progress,
                               plant=(plant_rig, opts.plant), config=config)
        out = matrix_lines(res)
        out.lines.append(f"{len(res.runs)} runs in {res.wall_time:.2f} s of simulation; "
                         f"wrote {opts.out}/metrics.json")
        return out
    check_outputs([opts.out], [opts.model, opts.plant], opts.force)
    sc = Scenario(model=model_rig, trajectory=get_trajectory(opts.trajectory),
                  payload=opts.payload, controller=opts.controller, plant=plant_rig)
    run = run_scenario(sc, config)
    write_run_csv(run.frame, opts.out)
    return Output([summary_line(sc.label, run_metrics(run.frame), run.wall_time)])


def run_paper_matrix(model_rig: Rig, model: Path, out: Path, force: bool,
                     progress: ProgressFactory = silent, *,
                     plant: tuple[Rig | None, Path | None] = (None, None),
                     config: SimConfig | None = None) -> MatrixResult:
    """The paper's matrix (slow and fast, 0 and 25 kg, the matrix controllers) on
    ``model_rig`` (read from ``model``) into the folder ``out``; ``plant`` is the
    simulated rig and its file when it differs from the model."""
    check_outputs([out / "metrics.json"], [model, plant[1]], force)
    trajs = tuple(get_trajectory(name) for name in MATRIX_TRAJECTORIES)
    spec = MatrixSpec(model=model_rig, trajectories=trajs, model_path=model,
                      plant=plant[0], plant_path=plant[1], config=config)
    n = len(trajs) * len(spec.payloads) * len(spec.controllers)
    with progress(n, "simulating") as advance:
        return run_matrix(spec, out, progress=advance)


def matrix_lines(res: MatrixResult) -> Output:
    """One line per run of a matrix: tracking error and supply energies."""
    out = Output()
    for r in res.runs:
        m = r.metrics
        out.lines.append(f"{r.label:<28} max|z1| {m.max_abs_z1 * 1e3:7.3f} mrad  "
                         f"final {m.final_abs_z1 * 1e3:7.4f} mrad  "
                         f"E_cp {m.E_cp / 1e3:7.3f} kJ  E_ls {m.E_ls / 1e3:7.3f} kJ")
    return out

"""``pvtool simulate``: one closed-loop run to a CSV (``--out -``: standard output), or the
paper's scenario matrix (with the overrunning-load scenario) to a folder of CSVs and
metrics.json.

``--payload`` is a number (kg) or a piecewise-constant schedule ``0@0,25@4.8`` (kg @ s);
``--disturbance`` a number (N m) or a schedule ``0@0,0@1,1000@2`` (N m @ s), linear
between its points and holding the last value (:mod:`pvtool.sim.schedule`).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from pvtool import __version__
from pvtool.commands import Output
from pvtool.control.gainsfile import load_settings, settings_toml
from pvtool.control.registry import controller_names
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import check_angles, get_trajectory
from pvtool.errors import InputError
from pvtool.fileio import check_folder, check_outputs
from pvtool.model.params import SUPPLY_MODELS, Rig
from pvtool.model.rigfile import load_rig
from pvtool.progress import ProgressFactory, silent
from pvtool.sim.engine import SimConfig
from pvtool.sim.matrix import (
    MATRIX_SUPPLIES,
    MatrixResult,
    MatrixSpec,
    matrix_files,
    overrunning_case,
    run_matrix,
    with_mode_names,
    write_run_csv,
)
from pvtool.sim.metrics import run_metrics, summary_line
from pvtool.sim.results import write_frame_csv
from pvtool.sim.scenario import Scenario, run_scenario
from pvtool.sim.schedule import Schedule, parse_schedule

#: ``--out`` of standard output (one run).
STDOUT = Path("-")
#: Trajectories of the paper's matrix.
MATRIX_TRAJECTORIES = ("slow", "fast")
#: Trajectory of the matrix's overrunning-load scenario.
OVERRUNNING_TRAJECTORY = "slow"


@dataclass(frozen=True)
class SimulateOptions:
    """Inputs of ``pvtool simulate``: the controller's model (and the plant unless
    ``plant`` is given), the output CSV (or folder with ``matrix``), the trajectory preset
    or TOML, the payload (kg, or a schedule ``0@0,25@4.8``; unknown to the controller),
    the controller, the RK4 substeps per period (``"auto"`` or a number), whether to
    replace outputs, the disturbance torque (N m, or a schedule; unknown to the
    controller), a gains file of the ARC settings (None: the defaults) and the supply
    model (``constant`` or ``load-sensing``; "": the model rig's for one run, both for
    the matrix)."""

    model: Path
    out: Path
    trajectory: str = "slow"
    payload: str = "0"
    controller: str = "offside"
    plant: Path | None = None
    matrix: bool = False
    substeps: str = "auto"
    force: bool = False
    disturbance: str = "0"
    gains: Path | None = None
    supply: str = ""


def plant_schedules(payload: str, disturbance: str) -> tuple[Schedule, Schedule]:
    """The ``--payload`` (kg, piecewise constant, >= 0) and ``--disturbance`` (N m,
    piecewise linear) schedules; ``InputError`` naming the option for bad text."""
    return (parse_schedule(payload, "--payload", "step", unit="kg", nonnegative=True),
            parse_schedule(disturbance, "--disturbance", "linear", unit="N m"))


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
    payload, disturbance = plant_schedules(opts.payload, opts.disturbance)
    if opts.matrix and (payload.values != (0.0,) or disturbance.values != (0.0,)):
        raise InputError("--payload/--disturbance: not with --matrix (the matrix has its "
                         "own payloads and disturbances)")
    if opts.controller not in controller_names():
        raise InputError(f"--controller {opts.controller}: choose one of "
                         f"{', '.join(controller_names())}")
    if opts.supply and opts.supply not in SUPPLY_MODELS:
        raise InputError(f"--supply {opts.supply}: choose one of {', '.join(SUPPLY_MODELS)}")
    config = sim_config(opts.substeps)
    model_rig = load_rig(opts.model)
    plant_rig = load_rig(opts.plant) if opts.plant else None
    settings = load_settings(opts.gains) if opts.gains else ControllerSettings()
    if opts.matrix and opts.out == STDOUT:
        raise InputError("--out -: --matrix writes a folder of runs, not one CSV; give a "
                         "folder")
    if opts.matrix:
        extras = MatrixExtras(plant_rig, opts.plant, config, settings, opts.gains,
                              (opts.supply,) if opts.supply else MATRIX_SUPPLIES)
        res = run_paper_matrix(model_rig, opts.model, opts.out, opts.force, progress, extras)
        out = matrix_lines(res)
        out.lines.append(f"{len(res.runs)} runs in {res.wall_time:.2f} s of simulation; "
                         f"wrote {opts.out}/metrics.json")
        return out
    to_stdout = opts.out == STDOUT
    if not to_stdout:
        check_outputs([opts.out], [opts.model, opts.plant, opts.gains], opts.force)
    trajectory = get_trajectory(opts.trajectory)
    for rig, path in ((model_rig, opts.model), (plant_rig, opts.plant)):
        if rig is not None:
            check_angles(trajectory, rig, f"--trajectory {opts.trajectory} on {path}")
    sc = Scenario(model=model_rig, trajectory=trajectory,
                  payload=payload, controller=opts.controller, plant=plant_rig,
                  disturbance=disturbance, settings=settings, supply=opts.supply)
    run = run_scenario(sc, config)
    metrics = run_metrics(run.frame)  # non-finite figures: diverged, nothing written
    line = summary_line(sc.label, metrics, run.wall_time)
    if to_stdout:
        with tempfile.TemporaryDirectory(prefix="pvtool-") as tmp:
            path = Path(tmp) / "run.csv"
            write_frame_csv(with_mode_names(run.frame), path, run_comments(sc, opts))
            return Output([line], data=path.read_text(encoding="utf-8"))
    write_run_csv(run.frame, opts.out, run_comments(sc, opts), force=opts.force)
    return Output([line])


def run_comments(sc: Scenario, opts: SimulateOptions) -> tuple[str, ...]:
    """The ``# `` lines of a single run's CSV: what ran, then the controller settings as
    a complete gains file (strip ``# `` to reuse it with ``--gains``)."""
    head = (f"pvtool {__version__} simulate: {sc.label}; model {opts.model}"
            + (f"; plant {opts.plant}" if opts.plant else "")
            + f"; supply {sc.supply_model}"
            + (f"; gains {opts.gains}" if opts.gains else "; default gains"))
    return (head, *settings_toml(sc.settings or ControllerSettings()).splitlines())


@dataclass(frozen=True)
class MatrixExtras:
    """What a matrix may change besides the model: the simulated rig and its file when it
    differs from the model, the engine settings, the ARC settings and the gains file they
    came from (metrics.json records both), and the supplies it runs on."""

    plant: Rig | None = None
    plant_path: Path | None = None
    config: SimConfig | None = None
    settings: ControllerSettings | None = None
    settings_path: Path | None = None
    supplies: tuple[str, ...] = MATRIX_SUPPLIES


def run_paper_matrix(model_rig: Rig, model: Path, out: Path, force: bool,
                     progress: ProgressFactory = silent,
                     extras: MatrixExtras = MatrixExtras()) -> MatrixResult:
    """The paper's matrix (slow and fast, 0 and 25 kg) and the overrunning-load scenario
    (slow, :func:`~pvtool.sim.matrix.overrunning_case`), each with the matrix
    controllers on each supply of ``extras``, on ``model_rig`` (read from ``model``) into
    the folder ``out``."""
    e = extras
    trajs = tuple(get_trajectory(name) for name in MATRIX_TRAJECTORIES)
    spec = MatrixSpec(model=model_rig, trajectories=trajs, model_path=model,
                      plant=e.plant, plant_path=e.plant_path, config=e.config,
                      cases=(overrunning_case(get_trajectory(OVERRUNNING_TRAJECTORY)),),
                      settings=e.settings, settings_path=e.settings_path,
                      supplies=e.supplies)
    check_folder(out)  # --matrix writes a folder
    # Every file the matrix writes (the run CSVs first), before any work.
    check_outputs(matrix_files(spec, out), [model, e.plant_path, e.settings_path], force)
    n = len(spec.all_cases()) * len(spec.controllers) * len(spec.supplies)
    with progress(n, "simulating") as advance:
        return run_matrix(spec, out, progress=advance)


def matrix_lines(res: MatrixResult) -> Output:
    """One line per run of a matrix: tracking error and supply energies."""
    out = Output()
    width = max([28, *(len(r.label) for r in res.runs)])
    for r in res.runs:
        m = r.metrics
        out.lines.append(f"{r.label:<{width}} max|z1| {m.max_abs_z1 * 1e3:7.3f} mrad  "
                         f"final {m.final_abs_z1 * 1e3:7.4f} mrad  "
                         f"E_supply {m.E_supply / 1e3:7.3f} kJ  "
                         f"balance {m.energy_balance_error * 100:.1e} %")
    return out

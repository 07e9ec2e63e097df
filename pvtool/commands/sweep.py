"""``pvtool sweep``: a Monte Carlo or sensitivity sweep of the closed loop over uncertain
plant parameters (spec: :mod:`pvtool.sweep.spec`; folder: :mod:`pvtool.sweep.results`).

``--workers N`` runs the tasks on N local processes (default: the number of cores; never
more than the sweep has tasks); ``--scheduler local`` on a Dask LocalCluster of N worker
processes, ``--scheduler
tcp://host:8786`` on a running Dask cluster (``pip install 'pvtool[dask]'``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pvtool.commands import Output
from pvtool.control.trajectory import check_angles
from pvtool.errors import InputError
from pvtool.fileio import physical
from pvtool.model.rigfile import load_rig
from pvtool.progress import ProgressFactory, silent
from pvtool.sweep.budget import sweep_size
from pvtool.sweep.driver import SweepJob, SweepOutcome, execute
from pvtool.sweep.run import Executor, process_executor
from pvtool.sweep.spec import load_spec


@dataclass(frozen=True)
class SweepOptions:
    """Inputs of ``pvtool sweep``: the controller's model (the plant is the model with
    each sample's parameters), the spec, the output folder, local workers (None: the
    number of cores) or a Dask scheduler (``local`` or an address), overrides of the
    spec's sample count and seed, ``resume`` and ``force``."""

    model: Path
    spec: Path
    out: Path
    workers: int | None = None
    scheduler: str | None = None
    samples: int | None = None
    seed: int | None = None
    resume: bool = False
    force: bool = False


def _executor(opts: SweepOptions, tag: str, tasks: int) -> tuple[Executor, str, bool]:
    """The executor, its description for sweep.json, and whether to compile here first;
    no more local workers than the sweep's ``tasks``."""
    workers = opts.workers if opts.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise InputError(f"--workers {workers}: give 1 or more")
    workers = min(workers, max(tasks, 1))
    if opts.scheduler is not None:
        if opts.workers is not None and opts.scheduler != "local":
            raise InputError("--workers: not with --scheduler ADDRESS (the cluster has "
                             "its workers); it sizes --scheduler local")
        from pvtool.sweep.dask_run import check_scheduler, dask_executor

        check_scheduler(opts.scheduler)
        where = (f"dask LocalCluster, {workers} workers" if opts.scheduler == "local"
                 else f"dask {opts.scheduler}")
        return dask_executor(opts.scheduler, workers, tag), where, opts.scheduler == "local"
    return process_executor(workers), f"local, {workers} workers", True


def run_sweep(opts: SweepOptions, progress: ProgressFactory = silent) -> SweepOutcome:
    """Run the sweep of ``opts``; the outcome (its ``output`` is not set: see
    :func:`sweep_output`)."""
    spec = load_spec(opts.spec, opts.samples, opts.seed)
    model = load_rig(opts.model)
    for i, sc in enumerate(spec.scenarios):  # every run of a scenario has these angles
        check_angles(sc.trajectory, model, f"{opts.spec}: scenario[{i}].trajectory "
                                           f"{sc.trajectory_ref}")
    tag = f"{os.getpid()}-{abs(hash((str(opts.out), spec.seed))) % 10**8}"
    executor, where, warm = _executor(opts, tag, sweep_size(spec).tasks)
    job = SweepJob(spec=spec, model=model, model_path=opts.model, out=physical(opts.out),
                   resume=opts.resume, force=opts.force, execution=where, warm=warm,
                   samples_key="--samples" if opts.samples is not None else "sweep.samples")
    return execute(job, executor, progress)


def sweep_output(res: SweepOutcome, out: Path) -> Output:
    """The lines to print: counts, worst max |z1| per scenario and controller, time."""
    f = res.table.frame
    lines = []
    for (traj, ctrl, supply), g in f.groupby(["trajectory", "controller", "supply"],
                                             sort=False):
        ok = g[g["status"] == "ok"]
        share = (ok["max_abs_z1"] < 0.01).sum() / len(g) if len(g) else 0.0
        worst = ok["max_abs_z1"].max() * 1e3 if len(ok) else float("nan")
        lines.append(f"{traj:<6} {ctrl:<21} {supply:<12} {len(g):5d} runs  "
                     f"failed {len(g) - len(ok):4d}  max|z1| < 10 mrad {share:6.1%}  "
                     f"worst {worst:8.3f} mrad")
    t = res.document["timings"]
    lines.append(f"{res.ran} runs now, {res.resumed} from chunk files, {res.failed} failed; "
                 f"{t['run_s']:.1f} s running ({res.document['execution']}); wrote "
                 f"{out}/results.csv and sweep.json")
    return Output(lines, list(res.notices))

"""A whole sweep: design, tasks, execution with resumable chunk files, the result files.

The folder layout is :mod:`pvtool.sweep.results`'s. A sweep folder is refused when it
holds an earlier sweep, unless ``resume`` (go on from its chunk files, which must have
this sweep's fingerprint) or ``force`` (start again: its chunk files are removed), and
when it holds any of the files a sweep writes (``results.csv``, ``worst.csv``,
``worst/run_*.toml`` ...) unless ``force`` (or ``resume`` of the sweep there), before any
work. The folder is locked while the sweep runs (:func:`pvtool.folderlock.folder_lock`:
a second sweep into it is refused), and the result files are renamed into place
together at the end; ``worst/`` then holds this sweep's plant files only.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from pvtool.errors import InputError
from pvtool.fileio import check_folder, check_outputs, file_sha256, output_set
from pvtool.folderlock import folder_lock
from pvtool.model.params import Rig
from pvtool.progress import ProgressFactory, silent
from pvtool.sim.engine import SimConfig
from pvtool.sweep import results as rs
from pvtool.sweep.budget import SweepSize, check_size, size_text
from pvtool.sweep.design import make_design
from pvtool.sweep.run import (
    ChunkTask,
    Executor,
    RunRow,
    make_tasks,
    plan_runs,
    started,
    warm_engines,
)
from pvtool.sweep.sensitivity import SENSITIVITY_CSV, SENSITIVITY_JSON, sobol_table
from pvtool.sweep.spec import SweepSpec, spec_record
from pvtool.sweep.worst import WORST_CSV, WORST_DIR, plant_file, rerun_command, worst_plants


@dataclass(frozen=True)
class SweepJob:
    """What to run: the spec, the controller's model and its file, the output folder,
    ``resume``/``force``, the engine settings, how it is executed (text for sweep.json)
    and whether the engines are compiled here first, their libraries handed to the
    workers (:mod:`pvtool.codegen.prebuilt`: workers on this machine share the cache and
    the code), and where the sample count came from (``--samples`` or
    ``sweep.samples``, for the message of a sweep too large to run)."""

    spec: SweepSpec
    model: Rig
    model_path: Path
    out: Path
    resume: bool = False
    force: bool = False
    config: SimConfig | None = None
    execution: str = "inline"
    warm: bool = True
    samples_key: str = "sweep.samples"


@dataclass(frozen=True)
class SweepOutcome:
    """A finished sweep: its table, sweep.json's document, runs run now and taken from
    the chunk files, failures, and notices to print."""

    table: rs.SweepTable
    document: dict
    ran: int
    resumed: int
    failed: int
    notices: tuple[str, ...]


def _final_files(out: Path, design_kind: str) -> list[Path]:
    files = [out / rs.RESULTS_CSV, out / rs.RESULTS_PARQUET, out / rs.SWEEP_JSON,
             out / WORST_CSV]
    if design_kind == "sobol":
        files += [out / SENSITIVITY_CSV, out / SENSITIVITY_JSON]
    return files


def _check_folder(job: SweepJob) -> None:
    """The folder rules of the module docstring (``out`` exists and is locked)."""
    out = Path(job.out)
    chunks = sorted((out / rs.CHUNK_DIR).glob("chunk_*.json"))
    earlier = bool(chunks) or os.path.lexists(out / rs.SWEEP_JSON)
    if earlier and not (job.resume or job.force):
        raise InputError(f"{out}: holds a sweep; pass --resume to go on or --force to "
                         "start again")
    # Like the matrix: every file there that this sweep would write needs --force
    # (or --resume of the sweep in the folder, whose files it completes).
    check_outputs(_final_files(out, job.spec.design) + _worst_files(out),
                  [job.model_path, Path(job.spec.source)],
                  force=job.force or (job.resume and earlier))
    if job.force:
        for c in chunks:
            c.unlink()


def _worst_files(out: Path) -> list[Path]:
    """The plant files of an earlier sweep's worst runs in ``out``."""
    return sorted((out / WORST_DIR).glob("run_*.toml"))


def _label(done: int, total: int, failed: int, t0: float, todo0: int) -> str:
    el = time.perf_counter() - t0
    left = total - done
    eta = el / max(done - (total - todo0), 1) * left
    return f"{done}/{total} runs, {failed} failed, ETA {eta:.0f} s"


def execute(job: SweepJob, executor: Executor, progress: ProgressFactory = silent,
            on_chunk: Callable[[int], None] | None = None) -> SweepOutcome:
    """Run ``job`` with ``executor`` (:mod:`pvtool.sweep.run`); ``progress`` gets one
    step per chunk (label: runs done, failures, ETA); ``on_chunk(index)`` after each
    chunk file is written. The folder is locked meanwhile (a live sweep's lock: exit 2).
    A sweep too large for the memory or the disk is refused first
    (:func:`pvtool.sweep.budget.check_size`)."""
    check_folder(job.out)
    if job.resume and job.force:
        raise InputError("--resume and --force: give one (--resume goes on, --force "
                         "starts again)")
    size = check_size(job.spec, job.out, job.samples_key, job.resume)
    with folder_lock(job.out, "sweep"):
        _check_folder(job)
        return _run(job, executor, progress, on_chunk, size)


def _run(job: SweepJob, executor: Executor, progress: ProgressFactory,
         on_chunk: Callable[[int], None] | None, size: SweepSize) -> SweepOutcome:
    """:func:`execute` once the folder is checked and locked; ``size`` is the sweep's
    plan (the first progress step, before the design is drawn)."""
    spec, out = job.spec, Path(job.out)
    t_start = time.perf_counter()
    with progress(2, "sweep") as step:
        step(f"plan: {size.runs} runs in {size.tasks} tasks, about "
             f"{size_text(size.memory)} of memory")
        design = make_design(spec)
        record = spec_record(spec)
        model_sha = file_sha256(job.model_path)
        fp = rs.fingerprint(record, model_sha)
        tasks = make_tasks(spec, design, job.model, job.config)
        done = rs.read_chunks(out, fp, len(tasks), [[r.run for r in t.runs] for t in tasks]
                              ) if job.resume else {}
        pending = tuple(t for t in tasks if t.index not in done)
        step(f"design: {design.n_sets} parameter sets; {len(pending)} tasks to run")
    n_runs = sum(len(t.runs) for t in tasks)
    resumed = sum(len(done[i].rows) for i in done)
    failed = sum(r.status != "ok" for c in done.values() for r in c.rows)
    n_done = resumed
    # the workers start (spawn, import) while this process warms the engines
    with started(executor, len(pending)) if pending else nullcontext():
        t_warm = time.perf_counter()
        if job.warm and pending:
            libraries = warm_engines(pending)
            pending = tuple(replace(t, libraries=libraries) for t in pending)
        t0 = time.perf_counter()
        with progress(len(pending), "sweep") as advance:
            for res in executor(pending):
                rs.write_chunk(out, fp, res)
                done[res.index] = res
                n_done += len(res.rows)
                failed += sum(r.status != "ok" for r in res.rows)
                advance(_label(n_done, n_runs, failed, t0, n_runs - resumed))
                if on_chunk:
                    on_chunk(res.index)
        t_run = time.perf_counter() - t0
    rows: dict[int, RunRow] = {r.run: r for c in done.values() for r in c.rows}
    table = rs.results_table(spec, design, plan_runs(spec, design), rows,
                             job.model.supply.model)
    timings = {"prepare_s": t0 - t_warm, "run_s": t_run,
               "total_s": time.perf_counter() - t_start,
               "engine_s": sum(r.wall for r in rows.values()),
               "task_s": sum(c.seconds for c in done.values()),
               "runs_now": n_runs - resumed, "runs_resumed": resumed}
    doc = _document(job, record, fp, model_sha, table, timings, len(tasks))
    notices = _write(job, table, doc, spec)
    return SweepOutcome(table, doc, n_runs - resumed, resumed, failed, tuple(notices))


def _document(job: SweepJob, record: dict, fp: str, model_sha: str, table: rs.SweepTable,
              timings: dict, n_tasks: int) -> dict:
    f = table.frame
    ok = f[f["status"] == "ok"]
    simulated = float(sum(job.spec.scenarios[int(i)].trajectory.t_end for i in ok["scenario"]))
    return {
        "pvtool_version": rs.versions()["pvtool"], "versions": rs.versions(),
        "spec": record, "spec_file": {"path": job.spec.source,
                                      "sha256": file_sha256(Path(job.spec.source))},
        "model": {"path": str(job.model_path), "sha256": model_sha},
        "seed": job.spec.seed, "design": job.spec.design, "fingerprint": fp,
        "runs": int(len(f)), "failed": int(len(f) - len(ok)), "tasks": n_tasks,
        "execution": job.execution, "timings": timings,
        "simulated_s": simulated,
    }


def _write(job: SweepJob, table: rs.SweepTable, doc: dict, spec: SweepSpec) -> list[str]:
    out = Path(job.out)
    with output_set(force=True) as outs:
        notices = rs.write_tables(table, out, outs)
        if spec.design == "sobol":
            sens = sobol_table(table, spec)
            sens.to_csv(outs.stage(out / SENSITIVITY_CSV), index=False)
            outs.stage(out / SENSITIVITY_JSON).write_text(
                sens.to_json(orient="records", indent=1), encoding="utf-8")
        plants = worst_plants(spec, job.model, table.frame)
        for run, text in plants.items():
            outs.stage(plant_file(out, run)).write_text(text, encoding="utf-8")
        for old in set(_worst_files(out)) - {plant_file(out, r) for r in plants}:
            outs.retire(old)  # an earlier sweep's worst run (--force, --resume)
        worst = table.frame.set_index("run").loc[list(plants)].reset_index()
        cmds = pd.DataFrame({"run": list(plants), "plant": [
            str(plant_file(out, r)) for r in plants], "command": [
            rerun_command(spec, row, str(job.model_path), out) for _, row in worst.iterrows()]})
        cmds.to_csv(outs.stage(out / WORST_CSV), index=False)
        outs.stage(out / rs.SWEEP_JSON).write_text(json.dumps(doc, indent=1, sort_keys=True),
                                                    encoding="utf-8")
    return notices


__all__ = ["ChunkTask", "SweepJob", "SweepOutcome", "execute"]

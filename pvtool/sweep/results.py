"""What a sweep writes into its folder.

::

    DIR/chunks/chunk_NNNNN.json   each finished task, written atomically when it ends:
                                  {"fingerprint": hex, "chunk": N, "rows": [...]}
    DIR/results.csv               one row per run (columns below), by run number
    DIR/results.parquet           the same table (needs pyarrow: pip install 'pvtool[parquet]')
    DIR/sweep.json                spec, seed, fingerprint, versions, timings, counts
    DIR/sensitivity.csv/.json     Sobol indices (design "sobol" only,
                                  :mod:`pvtool.sweep.sensitivity`)

Columns of the results: ``run`` (number), ``set`` (parameter set), ``block`` and
``point`` (Saltelli block and row, :mod:`pvtool.sweep.design`), ``scenario`` (index in
the spec), ``trajectory``, ``controller``, ``supply``, ``payload_schedule`` and
``disturbance_schedule`` (the scenario's schedules as text; a sampled ``payload``
replaces the first), one column per parameter (spec order, its unit in
:data:`pvtool.sweep.spec.PARAMETERS`), the metrics of :data:`pvtool.sweep.run.METRICS`
(SI units; the counts as whole numbers; empty for a failed run or where not defined)
and of :data:`pvtool.sweep.run.TEXT_METRICS`, ``status`` (``ok``/``failed``) and
``reason``.
Nothing in them depends on the machine or the clock except ``sweep.json``'s timings, so
a rerun of the same spec and seed writes the same results.

The fingerprint (SHA-256 of the spec record, the model file's bytes and pvtool's
version) ties chunk files to their sweep: ``--resume`` keeps the chunks with the
sweep's fingerprint and refuses a folder of another sweep.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import math
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pvtool import __version__
from pvtool.errors import InputError
from pvtool.fileio import OutputSet, write_text_atomic
from pvtool.jsondoc import read_json
from pvtool.sweep.design import Design
from pvtool.sweep.run import (
    COUNT_METRICS,
    METRICS,
    TEXT_METRICS,
    ChunkResult,
    RunPlan,
    RunRow,
)
from pvtool.sweep.spec import SweepSpec

CHUNK_DIR = "chunks"
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
SWEEP_JSON = "sweep.json"
#: Install line named when pyarrow is missing (results.parquet is then not written).
PARQUET_EXTRA = "pip install 'pvtool[parquet]'"


def fingerprint(record: dict[str, Any], model_sha256: str) -> str:
    """The sweep's fingerprint (module docstring)."""
    text = json.dumps({"spec": record, "model": model_sha256, "pvtool": __version__},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def chunk_path(out: Path, index: int) -> Path:
    """The file of chunk ``index``."""
    return Path(out) / CHUNK_DIR / f"chunk_{index:05d}.json"


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def write_chunk(out: Path, fp: str, res: ChunkResult) -> None:
    """Write a finished chunk atomically (temporary name, then rename)."""
    doc = {"fingerprint": fp, "chunk": res.index, "seconds": res.seconds,
           "rows": [{"run": r.run, "status": r.status, "reason": r.reason,
                     "metrics": [_num(m) for m in r.metrics], "wall": r.wall,
                     "text": list(r.text)}
                    for r in res.rows]}
    write_text_atomic(chunk_path(out, res.index), json.dumps(doc), force=True)


#: Statuses of a run row.
STATUSES = ("ok", "failed")


def read_chunks(out: Path, fp: str, n_chunks: int,
                runs: Sequence[Sequence[int]] = ()) -> dict[int, ChunkResult]:
    """The chunks already written in ``out`` for the sweep of fingerprint ``fp``;
    ``InputError`` for a chunk of another sweep or a damaged one (it names the file):
    rows that are not the runs of its task (``runs[i]``: the run numbers of chunk ``i``,
    when given) or of an unknown status."""
    found: dict[int, ChunkResult] = {}
    for i in range(n_chunks):
        path = chunk_path(out, i)
        if not path.is_file():
            continue
        doc, _ = read_json(path)
        if not isinstance(doc, dict) or doc.get("fingerprint") != fp:
            raise InputError(f"{path}: written by another sweep (other spec, seed, samples "
                             "or model); use --force to start again")
        try:
            rows = tuple(RunRow(int(r["run"]), str(r["status"]), str(r["reason"]),
                                tuple(float("nan") if m is None else float(m)
                                      for m in r["metrics"]), float(r["wall"]),
                                tuple(str(x) for x in r["text"]))
                         for r in doc["rows"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}: damaged chunk file; use --force to start "
                             "again") from None
        if any(len(r.metrics) != len(METRICS) or len(r.text) != len(TEXT_METRICS)
               for r in rows):
            raise InputError(f"{path}: written by a pvtool with other metrics; use --force "
                             "to start again")
        if ((runs and tuple(r.run for r in rows) != tuple(runs[i]))
                or any(r.status not in STATUSES for r in rows)):
            raise InputError(f"{path}: damaged chunk file (its rows are not the runs of "
                             f"chunk {i}); use --force to start again")
        found[i] = ChunkResult(i, rows, float(doc.get("seconds", 0.0)))
    return found


@dataclass(frozen=True)
class SweepTable:
    """The results of a sweep: one row per run (columns in the module docstring)."""

    frame: pd.DataFrame

    @property
    def failed(self) -> pd.DataFrame:
        """The failed runs."""
        return self.frame[self.frame["status"] != "ok"]


def results_table(spec: SweepSpec, design: Design, plans: tuple[RunPlan, ...],
                  rows: dict[int, RunRow], default_supply: str = "constant") -> SweepTable:
    """The results table from the plans and every run's row (``default_supply``: the
    supply model of the scenarios that do not name one, the model rig's)."""
    recs = []
    for p in plans:
        r = rows[p.run]
        sc = spec.scenarios[p.scenario]
        rec: dict[str, Any] = {
            "run": p.run, "set": p.set, "block": int(design.block[p.set]),
            "point": int(design.point[p.set]), "scenario": p.scenario,
            "trajectory": sc.trajectory.name, "controller": p.controller,
            "supply": sc.supply or default_supply, "payload_schedule": sc.payload.text,
            "disturbance_schedule": sc.disturbance.text}
        rec.update(design.set_values(p.set))
        rec.update(dict(zip(METRICS, r.metrics, strict=True)))
        rec.update(dict(zip(TEXT_METRICS, r.text, strict=True)))
        rec.update(status=r.status, reason=r.reason)
        recs.append(rec)
    frame = pd.DataFrame.from_records(recs)
    for k in COUNT_METRICS:  # whole numbers in the files, empty where not defined
        frame[k] = frame[k].round().astype("Int64")
    return SweepTable(frame)


def write_tables(table: SweepTable, out: Path, outs: OutputSet) -> list[str]:
    """Stage results.csv and results.parquet in ``outs``; the notices to print (no
    pyarrow: no Parquet)."""
    table.frame.to_csv(outs.stage(Path(out) / RESULTS_CSV), index=False)
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return [f"results.parquet not written: it needs pyarrow ({PARQUET_EXTRA})"]
    table.frame.to_parquet(outs.stage(Path(out) / RESULTS_PARQUET), index=False)
    return []


def read_table(folder: Path) -> SweepTable:
    """The results table of a sweep folder (results.csv; ``InputError`` naming it when
    missing or without the columns)."""
    path = Path(folder) / RESULTS_CSV
    if not path.is_file():
        raise InputError(f"{path}: no such file (not a finished sweep folder)")
    text = ("reason", "supply", "payload_schedule", "disturbance_schedule", *TEXT_METRICS)
    frame = pd.read_csv(path, keep_default_na=False, na_values=[""],
                        dtype=dict.fromkeys(text, str))
    need = {"run", "set", "controller", "trajectory", "status", *METRICS, *TEXT_METRICS}
    missing = sorted(need - set(frame.columns))
    if missing:
        raise InputError(f"{path}: column {missing[0]!r} missing (a sweep of another "
                         "pvtool: run it again)")
    for k in ("reason", "supply", *TEXT_METRICS):
        frame[k] = frame[k].fillna("").astype(str)
    _check_metrics(path, frame)
    return SweepTable(frame)


def _check_metrics(path: Path, frame: pd.DataFrame) -> None:
    """Refuse metrics that are not numbers, or not finite: a sweep writes finite figures
    (a run that diverged is ``failed``, its figures empty), so an ``inf`` is a damaged or
    edited file, and would rank as the worst run of the report."""
    for k in METRICS:
        values = pd.to_numeric(frame[k], errors="coerce")
        bad = (values.isna() & frame[k].notna()) | np.isinf(values)
        if bad.any():
            i = int(np.argmax(bad.to_numpy()))
            raise InputError(f"{path}: run {frame['run'].iloc[i]}: {k} = "
                             f"{frame[k].iloc[i]} is not a finite number (a sweep leaves "
                             "a figure empty, never infinite); run the sweep again")
        frame[k] = values


def versions() -> dict[str, str]:
    """Versions of Python and the libraries a sweep's numbers depend on."""
    import casadi
    import numpy
    import scipy

    out = {"pvtool": __version__, "python": platform.python_version(),
           "numpy": numpy.__version__, "scipy": scipy.__version__,
           "casadi": casadi.__version__, "pandas": pd.__version__}
    try:  # its installed version, without importing it (a second)
        out["distributed"] = importlib.metadata.version("distributed")
    except importlib.metadata.PackageNotFoundError:
        pass
    return out


def read_document(folder: Path) -> dict[str, Any]:
    """The ``sweep.json`` of a sweep folder."""
    path = Path(folder) / SWEEP_JSON
    if not path.is_file():
        raise InputError(f"{path}: no such file (not a finished sweep folder)")
    doc, _ = read_json(path)
    if not isinstance(doc, dict) or "spec" not in doc:
        raise InputError(f"{path}: not a pvtool sweep.json")
    return doc

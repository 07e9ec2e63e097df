"""Reading and checking the report's inputs: a run matrix directory (what
``pvtool simulate --matrix --out DIR`` writes) and, optionally, an identification
summary (``pvtool identify --summary``).

Every figure of merit is recomputed here from the run CSVs with
:func:`pvtool.sim.metrics.run_metrics`; ``metrics.json`` provides the run list and the
provenance (pvtool version, model hash), and its stored numbers are only compared with
the recomputed ones (a difference becomes a notice in the report).

All problems are ``InputError`` with a one-line message naming the file (and the key,
column or line).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from pvtool.errors import InputError
from pvtool.report.style import CONTROLLERS, scenario_key, scenario_title
from pvtool.sim.metrics import MODE_NAMES, run_metrics

#: Columns every run CSV must have (plant frame and controller logs used by the report).
REQUIRED_COLUMNS = ("t", "q", "qd", "P1", "P2", "q_d", "qd_d", "z1", "mode",
                    "E_cp", "E_ls", "W_mech", "E_thr")
#: Trajectories in report order (others follow alphabetically).
TRAJECTORY_ORDER = ("slow", "fast")
#: Relative tolerance when comparing metrics.json numbers with recomputed ones.
STORED_RTOL = 1e-6
#: Looser tolerance for metrics over time windows after mode changes: a sample on a
#: window boundary can fall in or out after the CSV's 10-digit rounding of ``t``.
WINDOW_RTOL = 0.05
#: File name of a run label: ``{trajectory}_{payload:g}kg_{controller}.csv``.
RUN_FILE_RE = re.compile(r"^.+_[0-9.eE+-]+kg_.+\.csv$")


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run_label(trajectory: str, payload_kg: float, controller: str) -> str:
    """``{trajectory}_{payload:g}kg_{controller}``, the run label and file stem."""
    return f"{trajectory}_{payload_kg:g}kg_{controller}"


# ------------------------------------------------------------------------ data model

@dataclass(frozen=True, eq=False)
class RunData:
    """One simulated run: its frame (SI units) and the metrics recomputed from it."""

    label: str
    path: Path
    sha256: str
    trajectory: str
    payload_kg: float
    controller: str
    frame: pd.DataFrame
    metrics: MappingProxyType


@dataclass(frozen=True, eq=False)
class Scenario:
    """A trajectory and a payload, with one run per controller (report order)."""

    trajectory: str
    payload_kg: float
    runs: MappingProxyType  # controller -> RunData

    @property
    def key(self) -> str:
        """``fast_25kg``."""
        return scenario_key(self.trajectory, self.payload_kg)

    @property
    def title(self) -> str:
        """``Fast trajectory, 25 kg payload``."""
        return scenario_title(self.trajectory, self.payload_kg)

    @property
    def short(self) -> str:
        """``fast, 25 kg``: the scenario in table rows."""
        return f"{self.trajectory}, {self.payload_kg:g} kg"

    @property
    def controllers(self) -> tuple[str, ...]:
        return tuple(self.runs)


@dataclass(frozen=True, eq=False)
class RunMatrix:
    """The runs of a matrix directory, grouped by scenario, with their provenance."""

    runs_dir: Path
    metrics_path: Path
    metrics_sha256: str
    pvtool_version: str
    model_path: str
    model_sha256: str
    scenarios: tuple[Scenario, ...]
    notices: tuple[str, ...] = ()
    plant_path: str = "not recorded"
    plant_sha256: str = "not recorded"

    @property
    def controllers(self) -> tuple[str, ...]:
        """Controllers present in every scenario, in report order."""
        return self.scenarios[0].controllers

    def runs(self) -> list[RunData]:
        """All runs, scenario by scenario."""
        return [r for sc in self.scenarios for r in sc.runs.values()]


@dataclass(frozen=True, eq=False)
class ValveIdent:
    """Identification result of one valve (flow gains in m^3/s/sqrt(Pa), grid in V)."""

    name: str
    identified: bool
    deadband: float | None
    deadband_se: float | None
    deadband_nominal: float | None
    opening_grid: np.ndarray
    K: np.ndarray            # NaN where not given
    K_se: np.ndarray         # NaN where not given
    K_nominal: np.ndarray
    knot_identified: np.ndarray  # bool
    knot_samples: np.ndarray     # int


@dataclass(frozen=True, eq=False)
class IdentSummary:
    """An identification summary (``pvtool identify --summary``), checked."""

    path: Path
    sha256: str
    pvtool_version: str
    inputs: tuple[dict, ...]
    beta: float | None
    beta_se: float | None
    beta_nominal: float | None
    beta_identified: bool
    valves: tuple[ValveIdent, ...]
    validation: dict | None = None
    equation_error: dict | None = None
    residual_autocorr: dict | None = None
    timing_s: Any = None
    notices: tuple[str, ...] = field(default=())


@dataclass(frozen=True, eq=False)
class ReportInputs:
    """Everything a report is built from."""

    matrix: RunMatrix
    ident: IdentSummary | None
    generated: str
    report_version: str

    @property
    def notices(self) -> tuple[str, ...]:
        return self.matrix.notices + (self.ident.notices if self.ident else ())

    def input_files(self) -> list[tuple[str, str, str]]:
        """``(role, path, sha256)`` of every file the report reads."""
        m = self.matrix
        rows = [("run list", str(m.metrics_path), m.metrics_sha256)]
        rows += [(f"run {r.label}", str(r.path), r.sha256) for r in m.runs()]
        if self.ident is not None:
            rows.append(("identification summary", str(self.ident.path), self.ident.sha256))
        return rows


# -------------------------------------------------------------------------- helpers

def _read_json(path: Path) -> tuple[Any, str]:
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from err
    try:
        return json.loads(raw.decode("utf-8")), hashlib.sha256(raw).hexdigest()
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: not valid JSON: {err}") from err


def _key(path: Path, d: Any, key: str, kind: type | tuple[type, ...], where: str = "",
         optional: bool = False) -> Any:
    """``d[key]`` checked to be a ``kind``; message names the file and dotted key."""
    name = f"{where}.{key}" if where else key
    if not isinstance(d, dict):
        raise InputError(f"{path}: {where or 'top level'} must be an object")
    if key not in d:
        if optional:
            return None
        raise InputError(f"{path}: missing key {name!r}")
    v = d[key]
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{path}: key {name!r} must be a finite number, got {v!r}")
        return float(v)
    if isinstance(v, bool) and kind is not bool:
        raise InputError(f"{path}: key {name!r} must be {_kind_name(kind)}, got {v!r}")
    if not isinstance(v, kind):
        raise InputError(f"{path}: key {name!r} must be {_kind_name(kind)}, got "
                         f"{type(v).__name__}")
    return v


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", dict: "an object", list: "a list", bool: "true or false",
             int: "an integer"}
    if isinstance(kind, tuple):
        return " or ".join(names.get(k, k.__name__) for k in kind)
    return names.get(kind, kind.__name__)


def _num_or_none(path: Path, d: dict, key: str, where: str) -> float | None:
    """A finite number or null (``None``); missing counts as null."""
    v = d.get(key) if isinstance(d, dict) else None
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{path}: key {where}.{key!r} must be a number or null, got {v!r}")
    return float(v)


def _num_list(path: Path, d: dict, key: str, where: str, *, nullable: bool = False,
              length: int | None = None, optional: bool = False) -> np.ndarray | None:
    """A list of finite numbers (``null`` -> NaN when ``nullable``) as a float array."""
    v = _key(path, d, key, list, where, optional=optional)
    if v is None:
        return None
    out = np.empty(len(v))
    for i, x in enumerate(v):
        if x is None and nullable:
            out[i] = np.nan
        elif isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise InputError(f"{path}: key '{where}.{key}[{i}]' must be a finite number, "
                             f"got {x!r}")
        else:
            out[i] = float(x)
    if length is not None and len(out) != length:
        raise InputError(f"{path}: key '{where}.{key}' has {len(out)} entries, expected "
                         f"{length}")
    return out


# ------------------------------------------------------------------------- run files

def load_run_csv(path: Path) -> pd.DataFrame:
    """Read and check one run CSV (columns :data:`REQUIRED_COLUMNS`, SI units)."""
    try:
        frame = pd.read_csv(path)
    except FileNotFoundError as err:
        raise InputError(f"{path}: run file not found") from err
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from err
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(f"{path}: not a readable CSV ({msg})") from err
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(f"{path}: missing column {missing[0]!r}")
    if len(frame) < 2:
        raise InputError(f"{path}: needs at least 2 data rows, has {len(frame)}")
    for c in REQUIRED_COLUMNS:
        col = frame[c]
        if not pd.api.types.is_numeric_dtype(col) or pd.api.types.is_bool_dtype(col):
            num = pd.to_numeric(col, errors="coerce")
            bad = int(np.flatnonzero(num.isna().to_numpy())[0])
            raise InputError(f"{path}: column {c!r}, line {bad + 2}: not a number "
                             f"({str(col.iloc[bad])[:30]!r})")
        vals = col.to_numpy(dtype=float)
        nonfinite = np.flatnonzero(~np.isfinite(vals))
        if nonfinite.size:
            i = int(nonfinite[0])
            raise InputError(f"{path}: column {c!r}, line {i + 2}: not a finite number "
                             f"({vals[i]!r})")
    t = frame["t"].to_numpy(dtype=float)
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputError(f"{path}: column 't', line {i + 2}: time does not increase "
                         f"({t[i]:.6g} s after {t[i - 1]:.6g} s)")
    mode = frame["mode"].to_numpy(dtype=float)
    bad = np.flatnonzero((np.abs(mode - np.rint(mode)) > 1e-9) | (mode < 1)
                         | (mode > len(MODE_NAMES)))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{path}: column 'mode', line {i + 2}: {mode[i]!r} is not a mode "
                         f"id 1..{len(MODE_NAMES)}")
    return frame


def _trajectory_rank(name: str) -> tuple[int, str]:
    return (TRAJECTORY_ORDER.index(name), "") if name in TRAJECTORY_ORDER \
        else (len(TRAJECTORY_ORDER), name)


def _controller_rank(name: str) -> tuple[int, str]:
    return (CONTROLLERS.index(name), "") if name in CONTROLLERS else (len(CONTROLLERS), name)


def _compare_stored(label: str, stored: Any, fresh: dict) -> list[str]:
    """Keys whose stored metrics.json number differs from the recomputed one."""
    if not isinstance(stored, dict):
        return []
    diff = []
    for k, v in fresh.items():
        s = stored.get(k)
        rtol = WINDOW_RTOL if k.endswith("_after_switch") else STORED_RTOL
        if isinstance(v, dict):
            if isinstance(s, dict) and any(
                    not _close(s.get(m), x, rtol) for m, x in v.items()):
                diff.append(k)
        elif s is not None and not _close(s, v, rtol):
            diff.append(k)
    return diff


def _close(a: Any, b: float, rtol: float) -> bool:
    if isinstance(a, bool) or not isinstance(a, int | float):
        return False
    return math.isclose(float(a), float(b), rel_tol=rtol, abs_tol=1e-9)


def load_matrix(runs_dir: Path) -> RunMatrix:
    """Read a run matrix directory: ``metrics.json`` and the run CSVs it lists.

    Checks that the run list and the files agree (every listed file exists, its name is
    its label, every run-like CSV in the directory is listed) and that every scenario
    has the three controllers ``offside``, ``constp0`` and ``conventional``. The metrics
    are recomputed from the CSVs.
    """
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        raise InputError(f"{runs_dir}: not a directory (give what `pvtool simulate "
                         "--matrix --out DIR` wrote)")
    mpath = runs_dir / "metrics.json"
    if not mpath.is_file():
        raise InputError(f"{mpath}: not found (give what `pvtool simulate --matrix --out "
                         "DIR` wrote)")
    doc, msha = _read_json(mpath)
    if not isinstance(doc, dict):
        raise InputError(f"{mpath}: top level must be an object")
    version = _key(mpath, doc, "pvtool_version", str)
    model_path, model_sha = _file_info(mpath, doc, "model")
    plant_path, plant_sha = _file_info(mpath, doc, "plant")
    entries = _key(mpath, doc, "runs", list)
    if not entries:
        raise InputError(f"{mpath}: key 'runs' is empty")
    notices: list[str] = []
    seen: dict[str, int] = {}
    grouped: dict[tuple[str, float], dict[str, RunData]] = {}
    for i, e in enumerate(entries):
        where = f"runs[{i}]"
        label = _key(mpath, e, "label", str, where)
        file = _key(mpath, e, "file", str, where)
        traj = _key(mpath, e, "trajectory", str, where)
        payload = _key(mpath, e, "payload_kg", float, where)
        ctrl = _key(mpath, e, "controller", str, where)
        expect = run_label(traj, payload, ctrl)
        if label != expect:
            raise InputError(f"{mpath}: {where}.label {label!r} does not match its "
                             f"trajectory, payload and controller ({expect!r})")
        if file != f"{label}.csv":
            raise InputError(f"{mpath}: {where}.file {file!r} should be '{label}.csv'")
        if label in seen:
            raise InputError(f"{mpath}: {where}: run {label!r} listed twice "
                             f"(also runs[{seen[label]}])")
        seen[label] = i
        path = runs_dir / file
        if not path.is_file():
            raise InputError(f"{path}: listed in {mpath.name} ({where}) but not found")
        frame = load_run_csv(path)
        metrics = run_metrics(frame).to_dict()
        stale = _compare_stored(label, e.get("metrics"), metrics)
        if stale:
            notices.append(f"{mpath.name}: stored metrics of {label} differ from the CSV "
                           f"({', '.join(stale[:4])}); the report uses the CSV")
        grouped.setdefault((traj, payload), {})[ctrl] = RunData(
            label=label, path=path, sha256=sha256_file(path), trajectory=traj,
            payload_kg=payload, controller=ctrl, frame=frame,
            metrics=MappingProxyType(metrics))
    listed = {f"{lab}.csv" for lab in seen}
    for p in sorted(runs_dir.glob("*.csv")):
        if RUN_FILE_RE.match(p.name) and p.name not in listed:
            raise InputError(f"{p}: run file not listed in {mpath.name}")
    scenarios = []
    for (traj, payload) in sorted(grouped, key=lambda k: (_trajectory_rank(k[0]), k[1])):
        runs = grouped[(traj, payload)]
        for c in CONTROLLERS:
            if c not in runs:
                raise InputError(f"{mpath}: scenario {scenario_key(traj, payload)} has no "
                                 f"{c!r} run (needed for the comparisons)")
        order = sorted(runs, key=_controller_rank)
        scenarios.append(Scenario(traj, payload, MappingProxyType({c: runs[c]
                                                                   for c in order})))
    ctrl_sets = {sc.controllers for sc in scenarios}
    if len(ctrl_sets) > 1:
        raise InputError(f"{mpath}: scenarios have different controller sets")
    return RunMatrix(runs_dir=runs_dir, metrics_path=mpath, metrics_sha256=msha,
                     pvtool_version=version, model_path=model_path, model_sha256=model_sha,
                     plant_path=plant_path, plant_sha256=plant_sha,
                     scenarios=tuple(scenarios), notices=tuple(notices))


#: Shown for a model or plant file that metrics.json does not record.
NOT_RECORDED = "not recorded"


def _file_info(path: Path, doc: dict, key: str) -> tuple[str, str]:
    """``(path, sha256)`` of ``doc[key]`` (an object or null); null or absent gives
    :data:`NOT_RECORDED` (``model`` must be present, ``plant`` may be absent)."""
    if key == "model" and key not in doc:
        raise InputError(f"{path}: missing key {key!r}")
    info = doc.get(key)
    if info is None:
        return NOT_RECORDED, NOT_RECORDED
    _key(path, doc, key, dict)
    return _key(path, info, "path", str, key), _key(path, info, "sha256", str, key)


# ------------------------------------------------------------ identification summary

def load_identification(path: Path) -> IdentSummary:
    """Read and check an identification summary JSON (schema in the module of
    ``pvtool identify --summary``; flow gains in m^3/s/sqrt(Pa), grid in V)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: identification summary not found")
    doc, sha = _read_json(path)
    if not isinstance(doc, dict):
        raise InputError(f"{path}: top level must be an object")
    version = _key(path, doc, "pvtool_version", str)
    inputs = _key(path, doc, "inputs", list)
    for i, item in enumerate(inputs):
        for k in ("path", "sha256", "role"):
            _key(path, item, k, str, f"inputs[{i}]")
    beta = _key(path, doc, "beta", dict)
    beta_id = _key(path, beta, "identified", bool, "beta")
    valves_doc = _key(path, doc, "valves", dict)
    valves = []
    for name in ("v1", "v2", "v3", "v4", "v5"):
        v = _key(path, valves_doc, name, dict, "valves")
        w = f"valves.{name}"
        db = _key(path, v, "deadband", dict, w)
        grid = _num_list(path, v, "opening_grid", w)
        n = len(grid)
        if n < 2 or np.any(np.diff(grid) <= 0):
            raise InputError(f"{path}: key '{w}.opening_grid' must have at least 2 "
                             "increasing entries")
        kid = _key(path, v, "knot_identified", list, w)
        if len(kid) != n or not all(isinstance(b, bool) for b in kid):
            raise InputError(f"{path}: key '{w}.knot_identified' must be {n} true/false "
                             "entries")
        samples = _num_list(path, v, "knot_samples", w, length=n)
        valves.append(ValveIdent(
            name=name, identified=_key(path, v, "identified", bool, w),
            deadband=_num_or_none(path, db, "value", f"{w}.deadband"),
            deadband_se=_num_or_none(path, db, "stderr", f"{w}.deadband"),
            deadband_nominal=_num_or_none(path, db, "nominal", f"{w}.deadband"),
            opening_grid=grid,
            K=_num_list(path, v, "K", w, nullable=True, length=n),
            K_se=_num_list(path, v, "K_stderr", w, nullable=True, length=n),
            K_nominal=_num_list(path, v, "K_nominal", w, length=n),
            knot_identified=np.asarray(kid, dtype=bool),
            knot_samples=samples.astype(int)))
    notices: list[str] = []
    validation = doc.get("validation")
    if validation is not None:
        w = "validation"
        _key(path, validation, "file", str, w)
        _key(path, validation, "horizon_s", float, w)
        _key(path, validation, "initial_state", str, w)
        _key(path, validation, "fit_P1", float, w)
        _key(path, validation, "fit_P2", float, w)
        t = _num_list(path, validation, "t", w)
        for k in ("P1_meas", "P1_sim", "P2_meas", "P2_sim"):  # null: a gap between stretches
            _num_list(path, validation, k, w, length=len(t), nullable=True)
    else:
        notices.append(f"{path.name}: no 'validation' section; validation figures omitted")
    eq = doc.get("equation_error")
    if eq is not None:
        _key(path, eq, "fit_P1", float, "equation_error")
        _key(path, eq, "fit_P2", float, "equation_error")
    ac = doc.get("residual_autocorr")
    if ac is not None:
        lags = _num_list(path, ac, "lags_s", "residual_autocorr")
        for k in ("P1", "P2"):
            _num_list(path, ac, k, "residual_autocorr", length=len(lags))
    else:
        notices.append(f"{path.name}: no 'residual_autocorr' section; figure omitted")
    timing = doc.get("timing_s")
    if timing is not None and not (isinstance(timing, int | float | dict)
                                   and not isinstance(timing, bool)):
        raise InputError(f"{path}: key 'timing_s' must be a number or an object of numbers")
    return IdentSummary(
        path=path, sha256=sha, pvtool_version=version, inputs=tuple(inputs),
        beta=_num_or_none(path, beta, "value", "beta"),
        beta_se=_num_or_none(path, beta, "stderr", "beta"),
        beta_nominal=_num_or_none(path, beta, "nominal", "beta"),
        beta_identified=beta_id, valves=tuple(valves), validation=validation,
        equation_error=eq, residual_autocorr=ac, timing_s=timing, notices=tuple(notices))


def load_inputs(runs_dir: Path, identify: Path | None, generated: str,
                report_version: str) -> ReportInputs:
    """Read and check all inputs of a report."""
    matrix = load_matrix(runs_dir)
    ident = load_identification(identify) if identify is not None else None
    return ReportInputs(matrix=matrix, ident=ident, generated=generated,
                        report_version=report_version)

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

import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import pandas as pd

from pvtool.errors import InputError, NumericalError
from pvtool.fileio import file_sha256
from pvtool.identify.results.summary import IdentificationSummary
from pvtool.jsondoc import key, read_json
from pvtool.model.params import SUPPLY_MODELS
from pvtool.report.floorfile import FloorFile, load_floors, shown_floors
from pvtool.report.runfile import REQUIRED_COLUMNS, load_run_csv  # noqa: F401
from pvtool.report.stored import STORED_RTOL, compare_stored, stored_metrics
from pvtool.report.style import CONTROLLERS, scenario_short, scenario_title
from pvtool.sim.metrics import RunMetrics, run_metrics
from pvtool.sim.scenario import has_disturbance, run_label, scenario_key
from pvtool.sim.schedule import Schedule, parse_schedule

#: Trajectories in report order (others follow alphabetically).
TRAJECTORY_ORDER = ("slow", "fast")
#: File name of a run label (:func:`pvtool.sim.scenario.run_label`):
#: ``{trajectory}_{payload}kg[@...][_{disturbance or name}]_{controller}.csv``.
RUN_FILE_RE = re.compile(r"^.+_[0-9.eE+-]+kg(@[^_]*)?_.+\.csv$")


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
    metrics: RunMetrics
    payload: Schedule = Schedule.constant(0.0, "step")
    disturbance: Schedule = Schedule.constant(0.0, "linear")
    name: str = ""
    supply: str = "constant"


@dataclass(frozen=True, eq=False)
class Scenario:
    """A trajectory, a payload (schedule) and a disturbance torque (schedule), with what
    the scenario shows (``name``), the supply model, and one run per controller (report
    order)."""

    trajectory: str
    payload: Schedule
    disturbance: Schedule
    name: str
    runs: MappingProxyType  # controller -> RunData
    supply: str = "constant"

    @property
    def payload_kg(self) -> float:
        """The payload at t = 0, kg."""
        return self.payload.initial

    @property
    def key(self) -> str:
        """``fast_25kg``, ``slow_0kg_overrunning-load`` (:func:`~pvtool.sim.scenario.
        scenario_key`)."""
        return scenario_key(self.trajectory, self.payload, self.disturbance, self.name,
                            self.supply)

    @property
    def motion_key(self) -> str:
        """The key without the supply: runs of the same motion on either supply."""
        return scenario_key(self.trajectory, self.payload, self.disturbance, self.name)

    @property
    def title(self) -> str:
        """``Fast trajectory, 25 kg payload``, ``Slow trajectory, no payload, overrunning
        load``."""
        return scenario_title(self.trajectory, self.payload, self.disturbance, self.name,
                              self.supply)

    @property
    def short(self) -> str:
        """``fast, 25 kg``: the scenario in table rows."""
        return scenario_short(self.trajectory, self.payload, self.disturbance, self.name,
                              self.supply)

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
    #: The ARC estimates the runs adapted (a nonzero rate in metrics.json's settings),
    #: None when it records no settings.
    adapted: tuple[str, ...] | None = None

    @property
    def controllers(self) -> tuple[str, ...]:
        """Controllers present in every scenario, in report order."""
        return self.scenarios[0].controllers

    def runs(self) -> list[RunData]:
        """All runs, scenario by scenario."""
        return [r for sc in self.scenarios for r in sc.runs.values()]


@dataclass(frozen=True, eq=False)
class IdentificationFile:
    """An identification summary as the report reads it: the file, its sha256, the
    report's notices about it (sections it lacks) and the checked content."""

    path: Path
    sha256: str
    summary: IdentificationSummary
    notices: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class ReportInputs:
    """Everything a report is built from."""

    matrix: RunMatrix
    ident: IdentificationFile | None
    generated: str
    report_version: str
    floors: tuple[FloorFile, ...] = ()

    @property
    def notices(self) -> tuple[str, ...]:
        _, floors = shown_floors(self.floors, {sc.key for sc in self.matrix.scenarios},
                                 self.matrix.model_sha256)
        return self.matrix.notices + (self.ident.notices if self.ident else ()) + floors

    def input_files(self) -> list[tuple[str, str, str]]:
        """``(role, path, sha256)`` of every file the report reads."""
        m = self.matrix
        rows = [("run list", str(m.metrics_path), m.metrics_sha256)]
        rows += [(f"run {r.label}", str(r.path), r.sha256) for r in m.runs()]
        if self.ident is not None:
            rows.append(("identification summary", str(self.ident.path), self.ident.sha256))
        rows += [(f"energy floor {f.scenario}", str(f.path), f.sha256) for f in self.floors]
        return rows


# ------------------------------------------------------------------------- run files

def _trajectory_rank(name: str) -> tuple[int, str]:
    return (TRAJECTORY_ORDER.index(name), "") if name in TRAJECTORY_ORDER \
        else (len(TRAJECTORY_ORDER), name)


def _scenario_rank(r: RunData) -> tuple:
    """Report order: the constant supply's scenarios first, then by trajectory, the
    paper's scenarios (no disturbance, no name) first, then by payload and disturbance."""
    extra = bool(r.name) or has_disturbance(r.disturbance)
    return (r.supply != "constant", _trajectory_rank(r.trajectory), extra, r.payload.initial,
            r.payload.text, r.disturbance.text, r.name)


def _controller_rank(name: str) -> tuple[int, str]:
    return (CONTROLLERS.index(name), "") if name in CONTROLLERS else (len(CONTROLLERS), name)


def _read_run(runs_dir: Path, mpath: Path, i: int, entry: Any, seen: dict[str, int],
              notices: list[str]) -> RunData:
    """Run ``i`` of metrics.json: its entry checked (``seen``: label -> index of the runs
    before), its CSV read and its metrics recomputed (a notice when the stored ones
    differ)."""
    where = f"runs[{i}]"
    label = key(mpath, entry, "label", str, where)
    file = key(mpath, entry, "file", str, where)
    traj = key(mpath, entry, "trajectory", str, where)
    payload_kg = key(mpath, entry, "payload_kg", float, where)
    ctrl = key(mpath, entry, "controller", str, where)
    payload, disturbance, name = _plant_side(mpath, entry, where, payload_kg)
    supply = key(mpath, entry, "supply", str, where) if "supply" in entry else "constant"
    if supply not in SUPPLY_MODELS:
        raise InputError(f"{mpath}: {where}.supply {supply!r}: expected one of "
                         f"{', '.join(SUPPLY_MODELS)}")
    expect = run_label(traj, payload, disturbance, ctrl, name, supply)
    if label != expect:
        raise InputError(f"{mpath}: {where}.label {label!r} does not match its "
                         f"trajectory, payload, disturbance, name and controller "
                         f"({expect!r})")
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
    try:
        metrics = run_metrics(frame)
    except NumericalError as err:  # a stored run: the file is at fault
        raise InputError(f"{path}: {err}; rerun it") from None
    stored = stored_metrics(entry.get("metrics"))
    _check_duration(path, mpath, stored, metrics)
    stale = compare_stored(stored, metrics)
    if stale:
        notices.append(f"{mpath.name}: stored metrics of {label} differ from the CSV "
                       f"({', '.join(stale[:4])}); the report uses the CSV")
    return RunData(label=label, path=path, sha256=file_sha256(path), trajectory=traj,
                   payload_kg=payload_kg, controller=ctrl, frame=frame, metrics=metrics,
                   payload=payload, disturbance=disturbance, name=name, supply=supply)


def _check_duration(path: Path, mpath: Path, stored: RunMetrics | None,
                    fresh: RunMetrics) -> None:
    """Refuse a run CSV that covers less time than metrics.json says it ran (a file cut
    at a line boundary: readable, but half a run)."""
    want = stored.duration if stored is not None else None
    if isinstance(want, bool) or not isinstance(want, int | float):
        return
    if fresh.duration < float(want) * (1.0 - STORED_RTOL) - 1e-9:
        raise InputError(f"{path}: run file shorter than its metrics say ({fresh.duration:.4g} "
                         f"s of the {float(want):.4g} s in {mpath.name}); it looks truncated: "
                         "rerun pvtool simulate --matrix")


def _plant_side(mpath: Path, entry: dict, where: str,
                payload_kg: float) -> tuple[Schedule, Schedule, str]:
    """Payload and disturbance schedules and the name of a metrics.json run entry (keys
    ``payload``, ``disturbance``, ``name``; files without them: ``payload_kg`` constant,
    no disturbance, no name); ``payload_kg`` must be the payload at t = 0."""
    text = entry.get("payload")
    if text is None:
        payload = Schedule.constant(payload_kg, "step")
    else:
        payload = parse_schedule(key(mpath, entry, "payload", str, where),
                                 f"{mpath}: {where}.payload", "step", unit="kg",
                                 nonnegative=True)
    if payload.initial != payload_kg:
        raise InputError(f"{mpath}: {where}.payload_kg {payload_kg:g} is not the payload "
                         f"schedule's value at t = 0 ({payload.initial:g})")
    text = entry.get("disturbance")
    disturbance = Schedule.constant(0.0, "linear") if text is None else parse_schedule(
        key(mpath, entry, "disturbance", str, where), f"{mpath}: {where}.disturbance",
        "linear", unit="N m")
    name = key(mpath, entry, "name", str, where) if "name" in entry else ""
    return payload, disturbance, name


def _scenarios(mpath: Path, runs: list[RunData]) -> tuple[Scenario, ...]:
    """The runs grouped by scenario (trajectory, payload schedule, disturbance, name),
    scenarios and controllers in report order; every scenario has the controllers of
    :data:`CONTROLLERS` and all have the same set."""
    grouped: dict[str, dict[str, RunData]] = {}
    first: dict[str, RunData] = {}
    for r in runs:
        k = scenario_key(r.trajectory, r.payload, r.disturbance, r.name, r.supply)
        grouped.setdefault(k, {})[r.controller] = r
        first.setdefault(k, r)
    scenarios = []
    for k in sorted(grouped, key=lambda k: _scenario_rank(first[k])):
        by_ctrl, r0 = grouped[k], first[k]
        for c in CONTROLLERS:
            if c not in by_ctrl:
                raise InputError(f"{mpath}: scenario {k} has no {c!r} run (needed for the "
                                 "comparisons)")
        order = sorted(by_ctrl, key=_controller_rank)
        scenarios.append(Scenario(r0.trajectory, r0.payload, r0.disturbance, r0.name,
                                  MappingProxyType({c: by_ctrl[c] for c in order}),
                                  r0.supply))
    if len({sc.controllers for sc in scenarios}) > 1:
        raise InputError(f"{mpath}: scenarios have different controller sets")
    return tuple(scenarios)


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
    doc, msha = read_json(mpath)
    if not isinstance(doc, dict):
        raise InputError(f"{mpath}: top level must be an object")
    version = key(mpath, doc, "pvtool_version", str)
    model_path, model_sha = _file_info(mpath, doc, "model")
    plant_path, plant_sha = _file_info(mpath, doc, "plant")
    entries = key(mpath, doc, "runs", list)
    if not entries:
        raise InputError(f"{mpath}: key 'runs' is empty")
    notices: list[str] = []
    seen: dict[str, int] = {}
    runs = [_read_run(runs_dir, mpath, i, e, seen, notices) for i, e in enumerate(entries)]
    listed = {f"{lab}.csv" for lab in seen}
    for p in sorted(runs_dir.glob("*.csv")):
        if RUN_FILE_RE.match(p.name) and p.name not in listed:
            raise InputError(f"{p}: run file not listed in {mpath.name}")
    return RunMatrix(runs_dir=runs_dir, metrics_path=mpath, metrics_sha256=msha,
                     pvtool_version=version, model_path=model_path, model_sha256=model_sha,
                     plant_path=plant_path, plant_sha256=plant_sha,
                     scenarios=_scenarios(mpath, runs), notices=tuple(notices),
                     adapted=_adapted(doc.get("settings")))


#: The ARC's estimates by their rate's place in the settings: [arc] gamma, then
#: [regulator] gamma_p.
ESTIMATE_NAMES = ("th1", "th2", "th3", "th4", "th5", "th6", "thb", "thQ")


def _adapted(settings: object) -> tuple[str, ...] | None:
    """The estimates with a nonzero adaptation rate in a metrics.json settings record
    (:func:`pvtool.control.gainsfile.settings_record`); None when it has none."""
    try:
        rates = [*settings["arc"]["gamma"], *settings["regulator"]["gamma_p"]]  # type: ignore[index]
        return tuple(n for n, g in zip(ESTIMATE_NAMES, rates, strict=True) if float(g) != 0.0)
    except (TypeError, KeyError, ValueError):
        return None


#: Shown for a model or plant file that metrics.json does not record.
NOT_RECORDED = "not recorded"


def _file_info(path: Path, doc: dict, name: str) -> tuple[str, str]:
    """``(path, sha256)`` of ``doc[name]`` (an object or null); null or absent gives
    :data:`NOT_RECORDED` (``model`` must be present, ``plant`` may be absent)."""
    if name == "model" and name not in doc:
        raise InputError(f"{path}: missing key {name!r}")
    info = doc.get(name)
    if info is None:
        return NOT_RECORDED, NOT_RECORDED
    key(path, doc, name, dict)
    return key(path, info, "path", str, name), key(path, info, "sha256", str, name)


# ------------------------------------------------------------ identification summary

def load_identification(path: Path) -> IdentificationFile:
    """Read and check an identification summary JSON (``pvtool identify --summary``),
    with :meth:`~pvtool.identify.results.summary.IdentificationSummary.from_dict`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: identification summary not found")
    doc, sha = read_json(path)
    summary = IdentificationSummary.from_dict(doc, path)
    notices: list[str] = []
    if summary.validation is None:
        notices.append(f"{path.name}: no 'validation' section; validation figures omitted")
    if summary.residual_autocorr is None:
        notices.append(f"{path.name}: no 'residual_autocorr' section; figure omitted")
    return IdentificationFile(path=path, sha256=sha, summary=summary, notices=tuple(notices))


def load_inputs(runs_dir: Path, identify: Path | None, generated: str,
                report_version: str, floors: tuple[Path, ...] = ()) -> ReportInputs:
    """Read and check all inputs of a report (``floors``: floor.json files or folders
    of them, :func:`~pvtool.report.floorfile.load_floors`)."""
    matrix = load_matrix(runs_dir)
    ident = load_identification(identify) if identify is not None else None
    return ReportInputs(matrix=matrix, ident=ident, generated=generated,
                        report_version=report_version, floors=load_floors(floors))

"""Identification pipeline: rig logs in, identified model (rig TOML) and summary out.

:func:`identify` reads the logs (:func:`pvtool.identify.readers.read_log`), preprocesses
them (:mod:`~pvtool.identify.preprocess`), runs the equation-error stage
(:mod:`~pvtool.identify.equation_error`) and the output-error stage
(:mod:`~pvtool.identify.output_error`; both in :func:`~pvtool.identify.stages.fit_logs`),
validates the result on a held-out log (:mod:`~pvtool.identify.validate`) and, with two
or more identification logs, by leave-one-log-out cross-validation
(:mod:`~pvtool.identify.crossval`). :mod:`~pvtool.identify.modelfile` writes the model
TOML.

The model is the rig schema with the identified values: ``fluid.beta``, each identified
valve's ``deadband`` and ``K`` (over the nominal ``opening_grid``; knots not identified
keep their nominal values, raised where needed to keep the table monotone), and
``supply.Ps`` / ``supply.Pt`` set to the medians of the measured supply and tank
pressures. Valves not identified keep their nominal map and deadband.

The summary (summary.json) is an :class:`~pvtool.identify.summary.IdentificationSummary`
(its schema is in :mod:`pvtool.identify.summary`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtool import __version__
from pvtool.errors import InputError
from pvtool.identify.crossval import leave_one_log_out
from pvtool.identify.equation_error import KNOT_REL_STDERR_MAX, Stage1Result
from pvtool.identify.gridterm import grid_figures
from pvtool.identify.modelfile import model_toml, provenance_date, save_model  # noqa: F401
from pvtool.identify.output_error import Stage2Result
from pvtool.identify.preprocess import Prepared, prepare
from pvtool.identify.pressure_model import Layout, PressureModel
from pvtool.identify.readers import ReadOptions, read_log
from pvtool.identify.shooting import DB_BOUND
from pvtool.identify.stages import (
    SELECTED,
    Progress,
    fit_logs,
    identified_rig,  # noqa: F401
    validation,
)
from pvtool.identify.subset import Subset
from pvtool.identify.summary import (
    ESTIMATED,
    NOMINAL,
    WITH_STDERR,
    Autocorrelation,
    CrossCorrelation,
    EquationErrorFit,
    Estimate,
    Excitation,
    IdentificationSummary,
    InputFile,
    Stage1Summary,
    Stage2Summary,
    SubsetSummary,
    SupplySummary,
    Timing,
    ValveSummary,
    ci95,
)
from pvtool.identify.twostep import NOMINAL_DEADBAND_SD
from pvtool.identify.validate import Validation
from pvtool.jsondoc import finite_or_none
from pvtool.model.params import VALVE_NAMES, Rig


@dataclass(frozen=True)
class IdentifyResult:
    """The identified model, the summary and the notices."""

    model: Rig
    summary: IdentificationSummary
    notices: tuple[str, ...]


def sha256_of(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def n_progress_steps(n_logs: int, validation: bool, cross_validate: bool = False) -> int:
    """How many times :func:`identify` calls ``progress`` (one step per fold of the
    cross-validation, made with two or more logs)."""
    folds = n_logs if cross_validate and n_logs >= 2 else 0
    return n_logs + (1 if validation else 0) + 2 + (1 if validation else 0) + 1 + folds


def identify(log_paths: Sequence[str | Path], rig: Rig, validation_path: str | Path | None,
             drop_bad_rows: bool = False, progress: Progress | None = None, *,
             rig_path: str | Path | None = None, read: ReadOptions | None = None,
             cross_validate: bool = False) -> IdentifyResult:
    """Identify beta, the deadbands and the flow tables from rig logs.

    Parameters
    ----------
    log_paths : identification logs (``RIG_LOG_FORMAT.md``), one sample rate
    rig : the nominal rig (geometry, valve dynamics, the grids and the nominal values kept
        for whatever the logs do not excite)
    validation_path : held-out log for validation, or None
    drop_bad_rows : drop rows with missing values instead of refusing the file
    progress : called with a label after each step (:func:`n_progress_steps` times)
    rig_path : file ``rig`` was read from, listed among the inputs
    read : channel map and text dialect of the logs (the range checks come from ``rig``)
    cross_validate : with two or more logs, also refit the model without each log in turn
        and validate it on that log (:mod:`~pvtool.identify.crossval`; one more fit per
        log), in the summary's ``cross_validation``

    Raises
    ------
    InputError
        A log breaks the format, the logs have different sample rates, or no valve is
        excited.
    """
    clock = [time.perf_counter()]
    log_paths = [Path(p) for p in log_paths]
    if not log_paths:
        raise InputError("identify: give at least one identification log")

    def step(label: str) -> None:
        if progress is not None:
            progress(label)

    val_path = Path(validation_path) if validation_path is not None else None
    read = dataclasses.replace(read or ReadOptions(), drop_bad_rows=drop_bad_rows)
    logs = _read_logs(log_paths, val_path, rig, read, step)

    def mark(label: str) -> None:
        clock.append(time.perf_counter())
        if label != SELECTED:
            step(label)

    fit = fit_logs(logs.preps, rig, mark)
    s1, s2, model, ident_rig, subset = fit.s1, fit.s2, fit.model, fit.ident_rig, fit.subset
    val = None
    if logs.val_prep is not None:
        val = validation(logs.val_prep, ident_rig, model)
        step("validation")
    full = _full_log_fits(logs, ident_rig, model) if subset.used else None
    step("validation on the full logs" if subset.used else "summary")
    clock.append(time.perf_counter())
    folds, t_folds = None, 0.0
    if cross_validate and len(logs.preps) >= 2:
        folds = leave_one_log_out(logs.preps, rig, step)
        t_folds = time.perf_counter() - clock[-1]
    notices = [*logs.notices, *_model_notices(rig, ident_rig, s1, s2),
               *(r.text() for r in fit.refits)]
    if subset.used:
        notices.insert(0, subset.text([p.name for p in logs.paths]))
    est = _Estimates(s1=s1, s2=s2, layout=model.layout)
    summary = _summary(rig, ident_rig, est, logs, val, notices,
                       _inputs(logs, rig_path), clock)
    summary = dataclasses.replace(
        summary, subset=_subset_summary(subset, logs.paths, full), cross_validation=folds,
        timing_s=dataclasses.replace(summary.timing_s, cross_validation=t_folds))
    return IdentifyResult(model=ident_rig, summary=summary, notices=tuple(notices))


@dataclass(frozen=True, eq=False)
class _Logs:
    """The logs read and preprocessed: identification logs, the validation log (or
    None), their paths and the notices of reading them."""

    paths: list[Path]
    preps: list[Prepared]
    val_path: Path | None
    val_prep: Prepared | None
    notices: list[str]


def _read_logs(paths: list[Path], val_path: Path | None, rig: Rig, read: ReadOptions,
               step: Progress) -> _Logs:
    """Read and preprocess the logs (``step`` after each), with their notices."""
    read = dataclasses.replace(
        read, v_range=(min(v.v_min for v in rig.valves), max(v.v_max for v in rig.valves)),
        vacuum_tolerance=rig.sensors.vacuum_tolerance)
    notices: list[str] = []
    preps: list[Prepared] = []
    for path in [*paths, *([val_path] if val_path is not None else [])]:
        log = read_log(path, options=read)
        notices += [f"{path.name}: {n}" for n in log.notices]
        preps.append(prepare(log, rig))
        step(f"read {path.name}")
    for p in preps:
        if p.n_cavitation:
            notices.append(f"{p.path.name}: {p.n_cavitation} samples "
                           f"({100.0 * p.n_cavitation / p.n:.2g}%) with a chamber pressure "
                           "near the vapour pressure (cavitation) and their neighbours "
                           "excluded")
    val_prep = preps.pop() if val_path is not None else None
    return _Logs(paths=paths, preps=preps, val_path=val_path, val_prep=val_prep,
                 notices=notices)


def _full_log_fits(logs: _Logs, ident_rig: Rig, model: PressureModel
                   ) -> list[tuple[float, float]]:
    """Free-run NRMSE fit % (P1, P2) of the identified model on each identification log
    in full (validation of a model fitted on a subset)."""
    return [(v.fit_P1, v.fit_P2) for v in (validation(p, ident_rig, model)
                                           for p in logs.preps)]


def _subset_summary(subset: Subset, paths: list[Path],
                    full: list[tuple[float, float]] | None) -> SubsetSummary:
    """The ``subset`` entry of the summary."""
    return SubsetSummary(
        used=subset.used, budget_s=subset.budget_s, segment_s=subset.segment_s,
        files=tuple(p.name for p in paths), seconds_used=subset.seconds_used,
        seconds_total=subset.seconds_total, segments=subset.segments,
        full_log_fit_P1=tuple(finite_or_none(f[0]) for f in full) if full else (),
        full_log_fit_P2=tuple(finite_or_none(f[1]) for f in full) if full else ())


def _knots_identified(s1: Stage1Result, i: int) -> list[bool]:
    """Which knots of valve ``i`` are identified (K[0] = 0 is exact and counts)."""
    ident = s1.free.valves[i]
    return [True] + [bool(ident and f) for f in s1.free.knots[i][1:]]


def _model_notices(rig: Rig, ident_rig: Rig, s1: Stage1Result, s2: Stage2Result
                   ) -> list[str]:
    """Notices on what was not identified, the bounds reached and the supply."""
    notices = []
    for i, (name, v) in enumerate(zip(VALVE_NAMES, rig.valves, strict=True)):
        if not s1.free.valves[i]:
            notices.append(f"{name}: not identified (not opened beyond its deadband long "
                           "enough at a real pressure drop): nominal map and deadband kept")
            continue
        kid = _knots_identified(s1, i)
        missing = [j for j in range(1, len(kid)) if not kid[j]]
        if missing:
            notices.append(f"{name}: knots at "
                           + ", ".join(f"{v.opening_grid[j]:g}" for j in missing)
                           + " V above the deadband not identified (too little data): "
                           "nominal values kept (raised to stay monotone)")
        if not s1.deadband_identified[i]:
            notices.append(f"{name}: deadband not identified (too little data just "
                           "above it): nominal deadband kept")
        elif abs(ident_rig.valves[i].deadband - s1.deadbands[i]) >= DB_BOUND - 1e-6:
            notices.append(f"{name}: the output-error deadband reached its bound "
                           f"({DB_BOUND} V from the equation-error value)")
    if not s2.converged:
        notices.append("output error: Gauss-Newton stopped at its iteration limit")
    Ps, Pt = ident_rig.supply.Ps, ident_rig.supply.Pt
    notices.append("supply.Ps and supply.Pt of the model are the medians of the measured "
                   f"supply and tank pressures ({Ps / 1e6:.4g} MPa, {Pt / 1e5:.3g} bar)")
    return notices


@dataclass(frozen=True, eq=False)
class _Estimates:
    """The results of both stages and the layout of the parameter vector."""

    s1: Stage1Result
    s2: Stage2Result
    layout: Layout

    @property
    def stderr_p(self) -> np.ndarray:
        """Robust standard errors of the parameter vector (Pa, V, m^3/s/sqrt(Pa); the
        HAC sandwich of :mod:`~pvtool.identify.output_error`)."""
        return np.sqrt(np.maximum(np.diag(self.s2.cov_p), 0.0))


def _valve_summaries(rig: Rig, ident_rig: Rig, est: _Estimates) -> dict[str, ValveSummary]:
    s1, se_p = est.s1, est.stderr_p
    out: dict[str, ValveSummary] = {}
    for i, (name, v) in enumerate(zip(VALVE_NAMES, rig.valves, strict=True)):
        ident = s1.free.valves[i]
        kid = _knots_identified(s1, i)
        sl = est.layout.knot_slice(i)
        kst = [ESTIMATED] + [_status(est.s2, sl.start + j - 1) if kid[j] else None
                             for j in range(1, len(v.opening_grid))]
        kse = [0.0] + [float(se_p[sl][j - 1]) if kst[j] in WITH_STDERR else None
                       for j in range(1, len(v.opening_grid))]
        cis = [None] + [ci95(float(k), e) for k, e in zip(ident_rig.valves[i].K[1:],
                                                           kse[1:], strict=True)]
        db_ident = s1.deadband_estimated(i)
        # a deadband stage 1 left nominal: NOMINAL with the design range as its SE; so is
        # the deadband of a valve not identified at all (no fit saw it)
        if ident:
            db_st = _status(est.s2, 1 + i)
            db_se = float(se_p[1 + i]) if db_st in WITH_STDERR else None
        else:
            db_st, db_se = NOMINAL, NOMINAL_DEADBAND_SD
        valve = ident_rig.valves[i]
        out[name] = ValveSummary(
            identified=bool(ident),
            deadband=Estimate(value=float(valve.deadband), stderr=db_se,
                              nominal=float(v.deadband), identified=db_ident, status=db_st,
                              ci95=ci95(float(valve.deadband), db_se)),
            opening_grid=tuple(float(g) for g in v.opening_grid),
            K=tuple(float(k) for k in valve.K),
            K_stderr=tuple(kse),
            K_nominal=tuple(float(k) for k in v.K),
            knot_identified=tuple(kid),
            knot_samples=tuple(int(c) for c in s1.knot_samples[i]),
            K_status=tuple(kst),
            K_ci95_low=tuple(None if c is None else c[0] for c in cis),
            K_ci95_high=tuple(None if c is None else c[1] for c in cis),
        )
    return out


def _scalar(s2: Stage2Result, est: _Estimates, j: int, value: float, nominal: float
            ) -> Estimate:
    """The :class:`Estimate` of the scalar at entry ``j`` of p (beta, alpha0): its status,
    robust SE and 95 % interval; identified with a relative SE up to
    :data:`KNOT_REL_STDERR_MAX`."""
    se, st = float(est.stderr_p[j]), _status(s2, j)
    return Estimate(value=float(value), stderr=se if st in WITH_STDERR else None,
                    nominal=float(nominal), status=st,
                    identified=bool(se <= KNOT_REL_STDERR_MAX * value),
                    ci95=ci95(float(value), se) if st in WITH_STDERR else None)


def _status(s2: Stage2Result, j: int) -> str:
    """Status of entry ``j`` of the parameter vector (estimated when not recorded)."""
    return s2.status_p[j] if j < len(s2.status_p) else ESTIMATED


def _inputs(logs: _Logs, rig_path: str | Path | None) -> list[InputFile]:
    """The input files with their SHA-256 and roles."""
    inputs = [InputFile(str(p), sha256_of(p), "identification") for p in logs.paths]
    if logs.val_path is not None:
        inputs.append(InputFile(str(logs.val_path), sha256_of(logs.val_path), "validation"))
    if rig_path is not None:
        inputs.append(InputFile(str(rig_path), sha256_of(rig_path), "nominal rig"))
    return inputs


def _summary(rig: Rig, ident_rig: Rig, est: _Estimates, logs: _Logs,
             val: Validation | None, notices: list[str], inputs: list[InputFile],
             clock: list[float]) -> IdentificationSummary:
    """The summary; ``clock``: the times at the start and after reading, stage 1, stage
    2 and validation (s)."""
    s1, s2 = est.s1, est.s2
    if val is not None:
        eq = EquationErrorFit(finite_or_none(val.eq_fit_P1), finite_or_none(val.eq_fit_P2),
                              "validation")
        acf = Autocorrelation(tuple(float(x) for x in val.lags_s),
                              tuple(float(x) for x in val.acf_P1),
                              tuple(float(x) for x in val.acf_P2))
        vsummary = val.summary(str(logs.val_path))
        ccf = CrossCorrelation("xLd (cylinder velocity)",
                               *(tuple(float(x) for x in a) for a in (
                                   val.ccf_lags_s, val.ccf_P1, val.ccf_P2)),
                               band=val.ccf_band)
    else:
        eq = EquationErrorFit(finite_or_none(s1.fit[0]), finite_or_none(s1.fit[1]),
                              "identification")
        acf = ccf = None
        vsummary = None
    t0, t_read, t_s1, t_s2, t_val = clock
    grid_knots, grid_rel = grid_figures(s2.p, s2.grid_var, est.layout)
    return IdentificationSummary(
        pvtool_version=__version__,
        inputs=tuple(inputs),
        beta=_scalar(s2, est, 0, ident_rig.fluid.beta, rig.fluid.beta),
        alpha0=_scalar(s2, est, est.layout.air, ident_rig.fluid.alpha0, rig.fluid.alpha0),
        valves=_valve_summaries(rig, ident_rig, est),
        supply=SupplySummary(Ps=ident_rig.supply.Ps, Pt=ident_rig.supply.Pt,
                             Ps_nominal=float(rig.supply.Ps), Pt_nominal=float(rig.supply.Pt)),
        validation=vsummary,
        equation_error=eq,
        residual_autocorr=acf, residual_crosscorr=ccf,
        stage1=Stage1Summary(beta=s1.beta, deadbands=tuple(s1.deadbands),
                             fit_head=finite_or_none(s1.fit[0]),
                             fit_rod=finite_or_none(s1.fit[1])),
        stage2=Stage2Summary(iterations=s2.iterations, converged=s2.converged,
                             samples=s2.n_samples, rms_P1=s2.rms[0], rms_P2=s2.rms[1],
                             fit_P1=finite_or_none(s2.fit[0]),
                             fit_P2=finite_or_none(s2.fit[1]),
                             stage1_cov_scale=float(s2.stage1_scale),
                             grid_knots=grid_knots, grid_se_rel_max=grid_rel),
        excitation=Excitation({p.path.name: p.n_cavitation for p in logs.preps}),
        notices=tuple(notices),
        timing_s=Timing(read=t_read - t0, stage1=t_s1 - t_read, stage2=t_s2 - t_s1,
                        validation=t_val - t_s2, total=time.perf_counter() - t0),
    )

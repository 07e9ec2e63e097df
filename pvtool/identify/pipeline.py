"""Identification: rig logs in, identified model (rig TOML) and summary out.

:func:`identify` runs the method of docs/identification.md in its order:

1. read each log (:func:`pvtool.identify.readers.read_log`) and preprocess it
   (:mod:`~pvtool.identify.estimation.preprocess`);
2. fit: the subset of long logs, stage 1, stage 2 from its starts, the identified model
   (:func:`~pvtool.identify.estimation.fit.fit_logs`);
3. the uncertainty of the fit and the estimate of every quantity
   (:mod:`pvtool.identify.uncertainty`);
4. validate on the held-out log, on the full logs of a subset fit, and, with two or
   more identification logs, leave one log out in turn
   (:mod:`pvtool.identify.evaluation`);
5. build the summary (:mod:`~pvtool.identify.results.build`); the model file is
   :func:`~pvtool.identify.results.modelfile.model_toml` of the result.

Every setting of the method comes from one :class:`~pvtool.identify.settings.IdentifySettings`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtool.errors import InputError
from pvtool.fileio import file_sha256
from pvtool.identify.blas import single_blas_thread
from pvtool.identify.estimation.fit import SELECTED, Fit, Progress, fit_logs, fit_notices
from pvtool.identify.estimation.preprocess import Prepared, prepare
from pvtool.identify.evaluation.crossval import Folds, fold_workers
from pvtool.identify.evaluation.validate import validate
from pvtool.identify.readers import ReadOptions, read_log
from pvtool.identify.readers.plausibility import check_physics, rate_notices
from pvtool.identify.results.build import Findings, build_summary
from pvtool.identify.results.summary import IdentificationSummary, InputFile, Timing
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty.compose import estimates, uncertainty
from pvtool.model.params import Rig


@dataclass(frozen=True)
class IdentifyResult:
    """The identified model, the summary and the notices."""

    model: Rig
    summary: IdentificationSummary
    notices: tuple[str, ...]


def n_progress_steps(n_logs: int, validation: bool, cross_validate: bool = False) -> int:
    """How many times :func:`identify` calls ``progress`` (one step per fold of the
    cross-validation, made with two or more logs)."""
    folds = n_logs if cross_validate and n_logs >= 2 else 0
    return n_logs + (1 if validation else 0) + 2 + (1 if validation else 0) + 1 + folds


class _Clock:
    """Wall-clock marks of the steps, s."""

    def __init__(self) -> None:
        self.t: dict[str, float] = {"start": time.perf_counter()}

    def mark(self, label: str) -> None:
        self.t[label] = time.perf_counter()

    def since(self, a: str, b: str) -> float:
        return self.t[b] - self.t[a]


def identify(log_paths: Sequence[str | Path], rig: Rig, validation_path: str | Path | None,
             progress: Progress | None = None, *,
             other_inputs: Sequence[tuple[str | Path, str]] = (),
             read: ReadOptions | None = None, cross_validate: bool = False,
             settings: IdentifySettings | None = None) -> IdentifyResult:
    """Identify beta, alpha0, the deadbands and the flow tables from rig logs.

    Parameters
    ----------
    log_paths : identification logs (docs/rig-logs.md), one sample rate
    rig : the nominal rig (geometry, valve dynamics, the grids and the nominal values kept
        for whatever the logs do not excite)
    validation_path : held-out log for validation, or None
    progress : called with a label after each step (:func:`n_progress_steps` times)
    other_inputs : the other files the identification read, listed among the inputs
        with their roles: ``(path, role)``, e.g. ``(rig file, "nominal rig")``,
        ``(settings file, "settings")``
    read : how to read the logs: channel map, text dialect, whether to drop rows with
        missing values (the range checks come from ``rig``)
    cross_validate : with two or more logs, also refit the model without each log in turn
        and validate it on that log (:mod:`~pvtool.identify.evaluation.crossval`; one more
        fit per log), in the summary's ``cross_validation``
    settings : the method's settings (default: :class:`IdentifySettings`'s defaults)

    Raises
    ------
    InputError
        A log breaks the format, the logs have different sample rates, or no valve is
        excited.
    """
    with single_blas_thread():
        return _identify(log_paths, rig, validation_path, progress,
                         other_inputs=other_inputs, read=read, cross_validate=cross_validate,
                         settings=settings)


def _identify(log_paths: Sequence[str | Path], rig: Rig, validation_path: str | Path | None,
              progress: Progress | None, *, other_inputs: Sequence[tuple[str | Path, str]],
              read: ReadOptions | None, cross_validate: bool,
              settings: IdentifySettings | None) -> IdentifyResult:
    """:func:`identify`, with one BLAS thread (:mod:`~pvtool.identify.blas`)."""
    settings = settings or IdentifySettings()
    clock = _Clock()
    log_paths = [Path(p) for p in log_paths]
    if not log_paths:
        raise InputError("identify: give at least one identification log")

    def step(label: str) -> None:
        if progress is not None:
            progress(label)

    def mark(label: str) -> None:
        clock.mark(label)
        if label != SELECTED:
            step(label)

    val_path = Path(validation_path) if validation_path is not None else None
    logs = _read_logs(log_paths, val_path, rig, read or ReadOptions(), step, settings)
    folds_run = (Folds(logs.preps, rig, settings, fold_workers(len(logs.preps)))
                 if cross_validate and len(logs.preps) >= 2 else None)
    with singular_as_input_error(log_paths), folds_run or nullcontext():
        fit = fit_logs(logs.preps, rig, settings, mark)
        unc = uncertainty(fit.s1, fit.s2, fit.stacked, rig, settings)
        fit = fit.lean()
        clock.mark("uncertainty")
        val = None
        if logs.val_prep is not None:
            val = validate(logs.val_prep, fit.ident_rig, fit.model, settings)
            step("validation")
        full = _full_log_fits(logs, fit, settings) if fit.subset.used else None
        step("validation on the full logs" if fit.subset.used else "summary")
        clock.mark("validation")
        folds = folds_run.results(step) if folds_run is not None else None
        clock.mark("folds")
    notices = [*logs.notices, *fit_notices(fit, settings)]
    if fit.subset.used:
        notices.insert(0, fit.subset.text([p.name for p in logs.paths]))
    findings = Findings(
        fit=fit, uncertainty=unc, estimates=estimates(fit, unc, settings),
        files=tuple(p.name for p in logs.paths),
        cavitation={p.path.name: p.n_cavitation for p in logs.preps},
        validation=val, validation_file=None if val_path is None else str(val_path),
        full_log_fits=full, folds=folds, inputs=_inputs(logs, other_inputs),
        notices=tuple(notices), timing=_timing(clock, folds is not None))
    summary = build_summary(findings, settings)
    return IdentifyResult(model=fit.ident_rig, summary=summary, notices=tuple(notices))


@contextmanager
def singular_as_input_error(paths: Sequence[Path]) -> Iterator[None]:
    """A singular system in the fit (numpy's LinAlgError, the data unable to determine
    the parameters) as an InputError naming the logs and the likely causes: never an
    internal error."""
    try:
        yield
    except np.linalg.LinAlgError as err:
        names = ", ".join(p.name for p in paths)
        raise InputError(
            f"{names}: the fit's equations are singular ({err}): the logs do not determine "
            "the parameters. Likely causes: a channel in the wrong unit or scaled "
            "(check the pressure units and a channel map's scale), a chamber pressure "
            "that does not follow the valves (a wrong or constant channel), or too little "
            "excitation (docs/rig-logs.md, \"Recommended excitation\")") from None


def _timing(clock: _Clock, folds: bool) -> Timing:
    """The wall times of the steps (``folds``: whether folds were made)."""
    clock.mark("end")
    return Timing(read=clock.since("start", SELECTED),
                  stage1=clock.since(SELECTED, "equation error"),
                  stage2=clock.since("equation error", "output error"),
                  uncertainty=clock.since("output error", "uncertainty"),
                  validation=clock.since("uncertainty", "validation"),
                  total=clock.since("start", "end"),
                  cross_validation=clock.since("validation", "folds") if folds else 0.0)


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
               step: Progress, settings: IdentifySettings) -> _Logs:
    """Read and preprocess the logs (``step`` after each), with their notices."""
    read = dataclasses.replace(
        read, v_range=(min(v.v_min for v in rig.valves), max(v.v_max for v in rig.valves)),
        vacuum_tolerance=rig.sensors.vacuum_tolerance)
    notices: list[str] = []
    preps: list[Prepared] = []
    for path in [*paths, *([val_path] if val_path is not None else [])]:
        log = read_log(path, options=read)
        checks = [*check_physics(log, rig), *rate_notices(
            log, rig, settings.preprocess.sg_window_s, settings.preprocess.sg_order)]
        notices += [f"{path.name}: {n}" for n in (*log.notices, *checks)]
        preps.append(prepare(log, rig, settings.preprocess))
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


def _full_log_fits(logs: _Logs, fit: Fit, settings: IdentifySettings
                   ) -> list[tuple[float, float]]:
    """Free-run NRMSE fit % (P1, P2) of the identified model on each identification log
    in full (validation of a model fitted on a subset)."""
    return [(v.fit_P1, v.fit_P2) for v in (validate(p, fit.ident_rig, fit.model, settings)
                                           for p in logs.preps)]


def _inputs(logs: _Logs, others: Sequence[tuple[str | Path, str]]
            ) -> tuple[InputFile, ...]:
    """The input files with their SHA-256 and roles."""
    inputs = [InputFile(str(p), file_sha256(p), "identification") for p in logs.paths]
    if logs.val_path is not None:
        inputs.append(InputFile(str(logs.val_path), file_sha256(logs.val_path), "validation"))
    inputs += [InputFile(str(p), file_sha256(p), role) for p, role in others]
    return tuple(inputs)

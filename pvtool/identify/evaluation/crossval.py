"""Leave-one-log-out cross-validation of the identification.

With two or more identification logs, each log k in turn is left out: the model is
fitted on the other logs by the same code as the main fit
(:func:`~pvtool.identify.estimation.fit.fit_logs`: subset choice, both stages, the
identified model) and validated by a free run on log k
(:func:`~pvtool.identify.evaluation.validate.validate`, the held-out log's validation).
Each fold gives the NRMSE fit % of P1 and P2 on the left-out log and the fold's beta and
deadbands, so the spread of the estimates over the folds shows how much they depend on
which logs were fitted. A fold the other logs cannot identify (no valve excited), or
that cannot be validated, is recorded with its reason instead of failing the
identification. It costs one more fit per log.

The folds do not depend on the main fit, so :class:`Folds` starts them before it, in
worker processes (``spawn``) on the cores the main fit leaves free, at most one per fold
(:func:`fold_workers`); each worker runs the same :func:`_fold` on the same data as the
sequential path, and the folds are returned in the order of the logs, so the result is
the same. With one core the folds run in this process after the main fit, one after
another, as before. The workers load the compiled pressure model from the compile cache
(``PVTOOL_CACHE_DIR``) that the main process shares; they end with it
(:func:`~pvtool.sweep.lifetime.die_with_parent`); like the main fit they use one BLAS
thread (:mod:`~pvtool.identify.blas`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import Future

from pvtool.errors import InputError
from pvtool.identify.blas import set_single_blas_thread, single_blas_thread
from pvtool.identify.estimation.fit import Fit, Progress, fit_logs
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.evaluation.validate import validate
from pvtool.identify.results.folds import CrossValidationFold
from pvtool.identify.settings import IdentifySettings
from pvtool.jsondoc import finite_or_none
from pvtool.model.params import Rig
from pvtool.sweep.lifetime import die_with_parent


def leave_one_log_out(preps: Sequence[Prepared], rig: Rig, settings: IdentifySettings,
                      step: Progress | None = None, workers: int = 0
                      ) -> tuple[CrossValidationFold, ...]:
    """The folds of leave-one-log-out cross-validation, in the order of ``preps``.

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs, at least two (one sample time).
    rig : Rig
        The nominal rig.
    settings : IdentifySettings
        The method's settings (those of the main fit).
    step : callable, optional
        Called with a label after each fold.
    workers : int
        Worker processes to run the folds on (0: this process, one after another).

    Returns
    -------
    tuple of CrossValidationFold
        Per log the fold that left it out (fit %, beta in Pa, deadbands in V, or the
        reason it could not be fitted or validated).
    """
    with single_blas_thread(), Folds(preps, rig, settings, workers) as folds:
        return folds.results(step)


def fold_workers(n_folds: int) -> int:
    """Worker processes for ``n_folds`` folds run alongside the main fit: the cores this
    process may use but one (the main fit's), at most one per fold; 0 on one core."""
    cores = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
             else os.cpu_count() or 1)
    return max(0, min(n_folds, cores - 1))


class Folds:
    """The leave-one-log-out folds, started on ``workers`` processes when made (0: run
    in this process by :meth:`results`). A context manager: leaving it stops the
    workers (at once when left by an exception, e.g. a failed main fit).

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs, at least two (one sample time).
    rig : Rig
        The nominal rig.
    settings : IdentifySettings
        The method's settings (those of the main fit).
    workers : int
        Worker processes (:func:`fold_workers`); 0 for none.
    """

    def __init__(self, preps: Sequence[Prepared], rig: Rig, settings: IdentifySettings,
                 workers: int) -> None:
        if len(preps) < 2:
            raise ValueError("leave-one-log-out needs at least two logs")
        self._tasks = [(held, [p for j, p in enumerate(preps) if j != k], rig, settings)
                       for k, held in enumerate(preps)]
        self._pool = None
        self._futures: list[Future] = []
        if workers > 0:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_worker, initargs=(os.getpid(),))
            self._futures = [self._pool.submit(_fold, *t) for t in self._tasks]

    def results(self, step: Progress | None = None) -> tuple[CrossValidationFold, ...]:
        """Per log the fold that left it out, in the order of the logs (``step`` called
        with a label as each is in); an error of a fold's fit is raised here."""
        folds = []
        for k, task in enumerate(self._tasks):
            folds.append(self._futures[k].result() if self._pool is not None
                         else _fold(*task))
            if step is not None:
                step(f"cross-validation without {task[0].path.name}")
        return tuple(folds)

    def __enter__(self) -> Folds:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if self._pool is None:
            return
        if exc_type is not None:
            for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


def _start_worker(parent: int) -> None:
    """A fold worker's start: end with ``parent``, one BLAS thread as in the main fit."""
    die_with_parent(parent)
    set_single_blas_thread()


def _fold(held: Prepared, rest: list[Prepared], rig: Rig, settings: IdentifySettings
          ) -> CrossValidationFold:
    """Fit on ``rest``, validate on ``held``."""
    name, names = held.path.name, tuple(p.path.name for p in rest)
    try:
        fit = fit_logs(rest, rig, settings)
    except InputError as err:
        return CrossValidationFold(file=name, fitted_on=names, reason=_reason(err))
    beta, deadbands = _estimates(fit)
    try:
        val = validate(held, fit.ident_rig, fit.model, settings)
    except InputError as err:
        return CrossValidationFold(file=name, fitted_on=names, beta=beta,
                                   deadbands=deadbands, reason=_reason(err))
    return CrossValidationFold(file=name, fitted_on=names,
                               fit_P1=finite_or_none(val.fit_P1),
                               fit_P2=finite_or_none(val.fit_P2), beta=beta,
                               deadbands=deadbands)


def _estimates(fit: Fit) -> tuple[float, tuple[float | None, ...]]:
    """beta (Pa) and the deadbands (V; None where not identified) of a fold's model."""
    s1, valves = fit.s1, fit.ident_rig.valves
    return float(fit.ident_rig.fluid.beta), tuple(
        float(v.deadband) if s1.deadband_estimated(i) else None
        for i, v in enumerate(valves))


def _reason(err: InputError) -> str:
    """The error's one line, without the command's prefix."""
    return str(err).removeprefix("identify: ")

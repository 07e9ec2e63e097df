"""The identification summary (``summary.json``): one typed description, written by
``pvtool identify --summary`` and read by ``pvtool report --identify``.

SI units throughout (Pa, V, m^3/s/sqrt(Pa), s, %); ``None`` (JSON ``null``) where a value is
not estimated or not finite. :meth:`IdentificationSummary.to_dict` gives the JSON document,
:meth:`IdentificationSummary.from_dict` checks one (one-line ``InputError`` naming the file
and the key) and builds the dataclasses. The document carries its layout version in
``format`` (:data:`SUMMARY_FORMAT`; a file without it is format 1, a newer one is refused).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pvtool.errors import InputError, check_format
from pvtool.identify.parameters import (
    ESTIMATED,
    STATUSES,
    WITH_STDERR,
    Estimate,
    status_of,
)
from pvtool.identify.results.folds import CrossValidationFold, parse_folds
from pvtool.jsondoc import key, num_list, num_or_none
from pvtool.model.params import VALVE_NAMES

#: Layout version of summary.json written by this pvtool.
SUMMARY_FORMAT = 1


def _u(unit: str) -> Any:
    return field(metadata={"unit": unit})


@dataclass(frozen=True)
class InputFile:
    """A file the identification read: path, sha256 and role (``identification``,
    ``validation`` or ``nominal rig``)."""

    path: str
    sha256: str
    role: str


@dataclass(frozen=True)
class ValveSummary:
    """One valve: whether identified, its deadband (V), its table K over ``opening_grid``
    (V above the deadband) in m^3/s/sqrt(Pa) with standard errors and nominal values,
    which knots were identified (K[0] = 0 counts as identified), how many usable
    samples informed each knot and the 95 % interval of each knot (None where not
    estimated; empty in a file written before intervals existed)."""

    identified: bool
    deadband: Estimate
    opening_grid: tuple[float, ...] = _u("V")
    K: tuple[float | None, ...] = _u("m^3/s/sqrt(Pa)")
    K_stderr: tuple[float | None, ...] = _u("m^3/s/sqrt(Pa)")
    K_nominal: tuple[float, ...] = _u("m^3/s/sqrt(Pa)")
    knot_identified: tuple[bool, ...] = ()
    knot_samples: tuple[int, ...] = ()
    K_status: tuple[str | None, ...] = ()
    K_ci95_low: tuple[float | None, ...] = field(default=(),
                                                 metadata={"unit": "m^3/s/sqrt(Pa)"})
    K_ci95_high: tuple[float | None, ...] = field(default=(),
                                                  metadata={"unit": "m^3/s/sqrt(Pa)"})


@dataclass(frozen=True)
class SupplySummary:
    """Supply and tank pressures of the model (medians of the logs) and nominal, Pa."""

    Ps: float = _u("Pa")
    Pt: float = _u("Pa")
    Ps_nominal: float = _u("Pa")
    Pt_nominal: float = _u("Pa")


@dataclass(frozen=True)
class ValidationSummary:
    """Free-run validation on the held-out log: NRMSE fit % of P1 and P2, the longest
    simulated stretch (s), how the initial states were set, and the series (Pa; at most
    2000 points, None outside the simulated stretches)."""

    file: str
    horizon_s: float
    initial_state: str
    n_stretches: int | None
    simulated_s: float | None
    excluded_s: float | None
    fit_P1: float | None
    fit_P2: float | None
    t: tuple[float | None, ...]
    P1_meas: tuple[float | None, ...]
    P1_sim: tuple[float | None, ...]
    P2_meas: tuple[float | None, ...]
    P2_sim: tuple[float | None, ...]


@dataclass(frozen=True)
class EquationErrorFit:
    """Pressure-rate NRMSE fit % of the equation error, on ``data`` (``validation`` or
    ``identification`` logs)."""

    fit_P1: float | None
    fit_P2: float | None
    data: str = "identification"


@dataclass(frozen=True)
class Autocorrelation:
    """Normalised autocorrelation of the free-run pressure residuals at ``lags_s`` (s)."""

    lags_s: tuple[float, ...]
    P1: tuple[float, ...]
    P2: tuple[float, ...]


@dataclass(frozen=True)
class CrossCorrelation:
    """Normalised cross-correlation of the free-run pressure residuals with the input
    ``input`` at ``lags_s`` (s; positive: the residual after the input), and the 95 %
    band of independent signals."""

    input: str
    lags_s: tuple[float, ...]
    P1: tuple[float, ...]
    P2: tuple[float, ...]
    band: float


@dataclass(frozen=True)
class Stage1Summary:
    """Equation-error stage: beta (Pa), deadbands (V), fit % of the two equations."""

    beta: float
    deadbands: tuple[float, ...]
    fit_head: float | None
    fit_rod: float | None


@dataclass(frozen=True)
class Stage2Summary:
    """Output-error stage: iterations, convergence, samples, residual RMS (Pa), fit % of P1, P2
    on the identification data, the factor on stage 1's covariance (twostep.discrepancy_scale),
    the knots whose SE has a grid term (gridterm) and its largest SE over the full-open gain."""

    iterations: int
    converged: bool
    samples: int
    rms_P1: float
    rms_P2: float
    fit_P1: float | None
    fit_P2: float | None
    stage1_cov_scale: float = 1.0
    grid_knots: int = 0
    grid_se_rel_max: float = 0.0


@dataclass(frozen=True)
class Excitation:
    """Samples with a chamber pressure near vapour pressure, per identification log."""

    cavitation_samples: dict[str, int]


@dataclass(frozen=True)
class SubsetSummary:
    """What the estimator fitted of long logs (:mod:`pvtool.identify.estimation.subset`): whether a
    subset was used (else all of the logs), the budget and segment length (s), per
    identification log its name, seconds used and total and segments chosen, and the
    free-run NRMSE fit % of the identified model on each log in full (empty without a
    subset)."""

    used: bool
    budget_s: float
    segment_s: float
    files: tuple[str, ...]
    seconds_used: tuple[float, ...]
    seconds_total: tuple[float, ...]
    segments: tuple[int, ...]
    full_log_fit_P1: tuple[float | None, ...] = ()
    full_log_fit_P2: tuple[float | None, ...] = ()


@dataclass(frozen=True)
class Timing:
    """Wall times of the steps, s (they differ from run to run): reading (with the
    subset's choice), stage 1, stage 2 from all its starts, the uncertainty, the
    validation, all of it, and the cross-validation folds: the time they add after the
    validation (they run beside the main fit on a machine of two or more cores; 0 when
    not made; the uncertainty 0 in a file written before it was timed apart from
    stage 2)."""

    read: float
    stage1: float
    stage2: float
    validation: float
    total: float
    cross_validation: float = 0.0
    uncertainty: float = 0.0


@dataclass(frozen=True, eq=False)
class IdentificationSummary:
    """Everything ``pvtool identify`` found (see the module docstring).

    ``valves`` maps v1..v5 to their :class:`ValveSummary`. ``validation`` and
    ``residual_autocorr`` are None without a validation log; ``cross_validation`` (the
    leave-one-log-out folds, :class:`CrossValidationFold`) None with one identification
    log, when switched off, or in a file written before it existed; ``supply``,
    ``stage1``, ``stage2``, ``excitation`` and ``timing_s`` may be None in a file written
    by hand.
    """

    pvtool_version: str
    inputs: tuple[InputFile, ...]
    beta: Estimate
    valves: dict[str, ValveSummary]
    supply: SupplySummary | None = None
    validation: ValidationSummary | None = None
    equation_error: EquationErrorFit | None = None
    residual_autocorr: Autocorrelation | None = None
    stage1: Stage1Summary | None = None
    stage2: Stage2Summary | None = None
    excitation: Excitation | None = None
    notices: tuple[str, ...] = ()
    timing_s: Timing | None = None
    subset: SubsetSummary | None = None
    residual_crosscorr: CrossCorrelation | None = None
    cross_validation: tuple[CrossValidationFold, ...] | None = None
    alpha0: Estimate | None = None  # entrained air (-); None in a file written before it
    format: int = SUMMARY_FORMAT

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (``format`` first, then the fields in order)."""
        doc = dataclasses.asdict(self)
        return {"format": doc.pop("format"), **doc}

    @classmethod
    def from_dict(cls, doc: Any, src: str | Path = "<summary>") -> IdentificationSummary:
        """Check a parsed summary.json and build it; one-line ``InputError`` naming
        ``src`` and the key otherwise."""
        return _parse(doc, str(src))


# ------------------------------------------------------------------------- reading


def _format(doc: dict, src: str) -> int:
    return check_format(src, "format", doc.get("format", 1), SUMMARY_FORMAT)


def _status(src: str, d: Any, where: str) -> str | None:
    if "status" not in d:
        return None
    st = key(src, d, "status", str, where)
    if st not in STATUSES:
        raise InputError(f"{src}: key '{where}.status' must be one of {', '.join(STATUSES)}")
    return st


def _interval(src: str, d: Any, where: str) -> tuple[float, float] | None:
    """The optional ``ci95`` of an estimate: null/absent or two numbers low <= high."""
    if d.get("ci95") is None:
        return None
    lo, hi = num_list(src, d, "ci95", where, length=2)
    if not lo <= hi:
        raise InputError(f"{src}: key '{where}.ci95' must be [low, high] with low <= high")
    return (lo, hi)


def _estimate(src: str, d: Any, where: str) -> Estimate:
    se = num_or_none(src, d, "stderr", where)
    status = status_of(se, _status(src, d, where))
    return Estimate(value=num_or_none(src, d, "value", where),
                    stderr=se if status in WITH_STDERR else None,
                    nominal=num_or_none(src, d, "nominal", where),
                    identified=key(src, d, "identified", bool, where), status=status,
                    ci95=_interval(src, d, where) if status in WITH_STDERR else None)


def _knot_status(src: str, v: dict, w: str, se: tuple, kid: list) -> tuple:
    """Per knot: its status (None where not identified); files without ``K_status``:
    from the standard errors (:func:`status_of`)."""
    st = v.get("K_status")
    if st is None:
        return tuple(None if not k else ESTIMATED if j == 0 else status_of(e, None)
                     for j, (e, k) in enumerate(zip(se, kid, strict=True)))
    if not isinstance(st, list) or len(st) != len(kid) or any(
            x is not None and x not in STATUSES for x in st):
        raise InputError(f"{src}: key '{w}.K_status' must be {len(kid)} entries of "
                         f"{', '.join(STATUSES)} or null")
    return tuple(st)


def _valve(src: str, valves: Any, name: str) -> ValveSummary:
    v = key(src, valves, name, dict, "valves")
    w = f"valves.{name}"
    grid = num_list(src, v, "opening_grid", w)
    n = len(grid)
    if n < 2 or any(b <= a for a, b in zip(grid, grid[1:], strict=False)):
        raise InputError(f"{src}: key '{w}.opening_grid' must have at least 2 increasing "
                         "entries")
    kid = key(src, v, "knot_identified", list, w)
    if len(kid) != n or not all(isinstance(b, bool) for b in kid):
        raise InputError(f"{src}: key '{w}.knot_identified' must be {n} true/false entries")
    samples = num_list(src, v, "knot_samples", w, length=n)
    se = num_list(src, v, "K_stderr", w, nullable=True, length=n)
    kst = _knot_status(src, v, w, se, kid)
    return ValveSummary(
        identified=key(src, v, "identified", bool, w),
        deadband=_estimate(src, key(src, v, "deadband", dict, w), f"{w}.deadband"),
        opening_grid=grid,
        K=num_list(src, v, "K", w, nullable=True, length=n),
        K_stderr=tuple(e if st in WITH_STDERR else None for e, st in zip(se, kst,
                                                                           strict=True)),
        K_nominal=num_list(src, v, "K_nominal", w, length=n),
        knot_identified=tuple(kid),
        knot_samples=tuple(int(s) for s in samples), K_status=kst,
        **{k: num_list(src, v, k, w, nullable=True, length=n) if v.get(k) is not None
           else () for k in ("K_ci95_low", "K_ci95_high")})


def _validation(src: str, d: Any) -> ValidationSummary | None:
    if d is None:
        return None
    w = "validation"
    t = num_list(src, d, "t", w)
    series = {k: num_list(src, d, k, w, length=len(t), nullable=True)
              for k in ("P1_meas", "P1_sim", "P2_meas", "P2_sim")}
    n = d.get("n_stretches") if isinstance(d, dict) else None
    return ValidationSummary(
        file=key(src, d, "file", str, w), horizon_s=key(src, d, "horizon_s", float, w),
        initial_state=key(src, d, "initial_state", str, w),
        n_stretches=int(n) if isinstance(n, int) and not isinstance(n, bool) else None,
        simulated_s=num_or_none(src, d, "simulated_s", w),
        excluded_s=num_or_none(src, d, "excluded_s", w),
        fit_P1=key(src, d, "fit_P1", float, w), fit_P2=key(src, d, "fit_P2", float, w),
        t=t, **series)


def _plain(cls: type, src: str, d: Any, where: str) -> Any:
    """A flat dataclass from the object ``d``: every field a key of the same name;
    numbers may be null where the field allows None."""
    if d is None:
        return None
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in d:
            if f.default is not dataclasses.MISSING:
                continue
            raise InputError(f"{src}: missing key '{where}.{f.name}'")
        kwargs[f.name] = d[f.name]
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()})
    except TypeError as err:
        raise InputError(f"{src}: key {where!r}: {err}") from None


def _parse(doc: Any, src: str) -> IdentificationSummary:
    if not isinstance(doc, dict):
        raise InputError(f"{src}: top level must be an object")
    fmt = _format(doc, src)
    version = key(src, doc, "pvtool_version", str)
    inputs = []
    for i, item in enumerate(key(src, doc, "inputs", list)):
        inputs.append(InputFile(*(key(src, item, k, str, f"inputs[{i}]")
                                  for k in ("path", "sha256", "role"))))
    beta = _estimate(src, key(src, doc, "beta", dict), "beta")
    valves_doc = key(src, doc, "valves", dict)
    valves = {name: _valve(src, valves_doc, name) for name in VALVE_NAMES}
    eq = doc.get("equation_error")
    if eq is not None:
        eq = EquationErrorFit(fit_P1=key(src, eq, "fit_P1", float, "equation_error"),
                              fit_P2=key(src, eq, "fit_P2", float, "equation_error"),
                              data=str(eq.get("data", "identification")))
    ac = doc.get("residual_autocorr")
    if ac is not None:
        lags = num_list(src, ac, "lags_s", "residual_autocorr")
        ac = Autocorrelation(lags, *(num_list(src, ac, k, "residual_autocorr",
                                              length=len(lags)) for k in ("P1", "P2")))
    timing = doc.get("timing_s")
    if timing is not None and not (isinstance(timing, dict) and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in timing.values())):
        raise InputError(f"{src}: key 'timing_s' must be an object of numbers")
    exc = doc.get("excitation")
    return IdentificationSummary(
        pvtool_version=version, inputs=tuple(inputs), beta=beta, valves=valves,
        supply=_plain(SupplySummary, src, doc.get("supply"), "supply"),
        validation=_validation(src, doc.get("validation")), equation_error=eq,
        residual_autocorr=ac, stage1=_plain(Stage1Summary, src, doc.get("stage1"), "stage1"),
        stage2=_plain(Stage2Summary, src, doc.get("stage2"), "stage2"),
        excitation=Excitation(dict(exc.get("cavitation_samples", {})))
        if isinstance(exc, dict) else None,
        notices=tuple(str(n) for n in doc.get("notices", ())),
        timing_s=_plain(Timing, src, timing, "timing_s"),
        subset=_plain(SubsetSummary, src, doc.get("subset"), "subset"),
        residual_crosscorr=_plain(CrossCorrelation, src, doc.get("residual_crosscorr"),
                                  "residual_crosscorr"),
        cross_validation=parse_folds(src, doc.get("cross_validation")), format=fmt,
        alpha0=None if doc.get("alpha0") is None else _estimate(src, doc["alpha0"], "alpha0"))

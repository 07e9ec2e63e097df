"""Settings of the identification method: every number that steers it, in one place.

:class:`IdentifySettings` groups them by the step that uses them: preprocessing
(:class:`PreprocessSettings`), stage 1 (:class:`EquationErrorSettings`), stage 2
(:class:`OutputErrorSettings`) and its other starts (:class:`StartsSettings`), the
uncertainty (:class:`UncertaintySettings`), the
subset of long logs (:class:`SubsetSettings`) and the validation
(:class:`ValidationSettings`). :func:`pvtool.identify.pipeline.identify` takes one and
passes each part down to the functions of its step, explicitly: nothing reads a module
global, so a test or a benchmark that needs another value passes other settings
(``dataclasses.replace``). Units and meaning are in each field's metadata (``unit``,
``doc``); the method behind them is docs/identification.md. ``pvtool identify --settings
FILE`` reads a settings file (:func:`load_settings`; ``[identify]`` with its ``format``,
then one table per part, any subset of the keys), ``pvtool identify --print-settings``
writes the defaults complete with units (:func:`settings_toml`).

What is not here is not a choice of the method: the solvers' internal scalings (units of
their unknowns), batch sizes that bound memory without changing a result, and the
compiled functions' chunk lengths.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from pvtool.errors import InputError
from pvtool.settingsfile import setting as _f  # one per field below
from pvtool.settingsfile import settings_from_dict, settings_text
from pvtool.tomlfile import read_toml

#: Layout version of identification settings files written by this pvtool.
SETTINGS_FORMAT = 1


@dataclass(frozen=True)
class PreprocessSettings:
    """Filters and the usable-sample mask of each log (docs/identification.md,
    "Preprocessing")."""

    sg_window_s: float = _f(0.015, "s", "Savitzky-Golay window for smoothing and "
                            "differentiating the signals")
    sg_order: int = _f(3, "-", "polynomial order of the Savitzky-Golay filter")
    cavitation_limit: float = _f(-0.3e5, "Pa", "chamber pressures (gauge) below this mark "
                                 "samples unusable: near the vapour and air-release "
                                 "pressure the compressibility model does not hold")
    cavitation_margin_s: float = _f(0.03, "s", "samples this close to a cavitation sample "
                                    "are unusable too")
    edge_s: float = _f(0.05, "s", "samples this close to either end of a log are unusable "
                       "(filter edges, unknown initial valve state)")


@dataclass(frozen=True)
class EquationErrorSettings:
    """Stage 1: the excitation rules, the knots' significance and the deadband search
    (docs/identification.md, "Stage 1: equation error")."""

    knot_weight_min: float = _f(0.25, "-", "smallest basis weight for a sample to count "
                                "for a knot")
    dp_min_factor: float = _f(2.0, "-", "pressure drop, in units of the rig's dPt, above "
                              "which a sample counts for a knot")
    knot_seconds_min: float = _f(0.3, "s", "least data that informs an identified knot")
    knot_rel_stderr_max: float = _f(0.25, "-", "largest relative standard error of an "
                                    "identified knot (and of an identified beta, alpha0)")
    valve_seconds_min: float = _f(0.5, "s", "least time a valve is open beyond its nominal "
                                  "deadband (+0.3 V) at a real pressure drop to be "
                                  "identified")
    db_range: float = _f(1.2, "V", "deadband search: half-range around the nominal value")
    db_coarse: float = _f(0.1, "V", "deadband search: coarse step")
    db_fine: float = _f(0.02, "V", "deadband search: fine step around each coarse minimum")
    db_sweeps: int = _f(4, "-", "most block-coordinate sweeps of the deadband search (it "
                        "stops when no deadband moves by more than db_fine)")
    db_stride: int = _f(2, "-", "every how many samples are used to score a deadband "
                        "candidate")
    first_segment_min: float = _f(0.1, "-", "smallest ratio K[j] / K[j+1] of an admissible "
                                  "table at the knots up to start_check_v: a flatter start "
                                  "is the same map with the deadband a grid step higher")
    start_check_v: float = _f(3.0, "V", "opening above the deadband up to which a table's "
                              "start is checked")


@dataclass(frozen=True)
class OutputErrorSettings:
    """Stage 2: the pressure model, the shooting windows, the parametrisation and the
    Gauss-Newton iterations (docs/identification.md, "Stage 2: output error")."""

    substep: float = _f(2.5e-4, "s", "largest integration substep of the pressure model")
    interval_s: float = _f(0.1, "s", "length of a shooting interval")
    window_max_s: float = _f(2.0, "s", "longest window of chained intervals; longer "
                             "stretches are split, each window from its own estimated "
                             "initial pressures")
    db_bound: float = _f(0.3, "V", "deadband bound around the stage-1 value")
    k_max_factor: float = _f(5.0, "-", "upper bound of a knot increment, in units of the "
                             "largest nominal gain")
    air_max: float = _f(0.1, "-", "largest alpha0")
    freeze_rel: float = _f(0.3, "-", "a knot increment or alpha0 keeps its stage-1 value "
                           "when its standard error at the start (scaled by the square "
                           "root of the interval samples) exceeds this fraction of it")
    freeze_db: float = _f(0.05, "V", "a deadband keeps its stage-1 value when its standard "
                          "error at the start (scaled alike) exceeds this")
    max_iter: int = _f(8, "-", "most Gauss-Newton iterations")
    tol: float = _f(1.0e-3, "-", "relative decrease of the merit that ends the iterations")
    defect_weight: float = _f(100.0, "-", "weight of the continuity defects in the line "
                              "search's merit")


@dataclass(frozen=True)
class StartsSettings:
    """The other starts of stage 2 (docs/identification.md, "Multiple starts"): each
    costs both stages once more where it applies."""

    joint_fit: bool = _f(True, "0/1", "also start from stage 1's deadbands moved to where "
                         "its joint fit's residual is lower")
    flat_start: bool = _f(True, "0/1", "also start with a deadband a grid step higher "
                          "where a table ends with a flat first segment")


@dataclass(frozen=True)
class UncertaintySettings:
    """The standard errors (docs/identification.md, "Uncertainty")."""

    hac_s: float = _f(0.5, "s", "bandwidth of the Bartlett kernel over the scores, within "
                      "a shooting window (stage 2) and over the samples (stage 1)")
    nominal_deadband_sd: float = _f(1.0 / math.sqrt(12.0), "V", "standard deviation of a "
                                    "deadband held at its nominal value: the cartridges' "
                                    "range 1.5..2.5 V as a uniform distribution")
    db_step: float = _f(1.0e-3, "V", "step of the central difference of stage 1's "
                        "regressors in a deadband")
    scale_stage1: bool = _f(True, "0/1", "scale stage 1's covariance by its discrepancy "
                            "with stage 2 on the parameters both estimate (off: stage 1's "
                            "own sandwich)")


@dataclass(frozen=True)
class SubsetSettings:
    """The excitation-chosen subset of long logs (docs/identification.md, "Long
    logs")."""

    budget_s: float = _f(200.0, "s", "most identification data fitted, all logs "
                         "together; longer logs are fitted on a subset")
    segment_s: float = _f(4.0, "s", "length of the segments the subset is made of (a "
                          "multiple of the 2 s shooting windows, well beyond the 0.25 s "
                          "over which the residuals are correlated)")
    join_mask_s: float = _f(0.02, "s", "time masked on each side of a join of two "
                            "segments")


@dataclass(frozen=True)
class ValidationSettings:
    """The free-run validation (docs/identification.md, "Validation and
    cross-validation")."""

    min_stretch_s: float = _f(0.5, "s", "shortest cavitation-free stretch simulated")
    max_lag_s: float = _f(0.25, "s", "largest lag of the residual correlations")
    n_lags: int = _f(126, "-", "points of the residual autocorrelation")
    max_points: int = _f(2000, "-", "most points of each time series in the summary")


@dataclass(frozen=True)
class IdentifySettings:
    """Everything that steers identification, by step (module docstring)."""

    preprocess: PreprocessSettings = field(default_factory=PreprocessSettings)
    equation_error: EquationErrorSettings = field(default_factory=EquationErrorSettings)
    output_error: OutputErrorSettings = field(default_factory=OutputErrorSettings)
    starts: StartsSettings = field(default_factory=StartsSettings)
    uncertainty: UncertaintySettings = field(default_factory=UncertaintySettings)
    subset: SubsetSettings = field(default_factory=SubsetSettings)
    validation: ValidationSettings = field(default_factory=ValidationSettings)


def settings_toml(settings: IdentifySettings) -> str:
    """The complete settings file of ``settings`` (every field, with its unit)."""
    return settings_text(settings, "identify", SETTINGS_FORMAT,
                         "pvtool identification settings (pvtool identify --settings FILE), "
                         "SI units")


def default_toml() -> str:
    """The settings file of the defaults (``pvtool identify --print-settings``)."""
    return settings_toml(IdentifySettings())


#: Settings that may be zero or negative (the others must be positive).
_SIGNED = {"cavitation_limit": "negative", "first_segment_min": "non-negative"}


def settings_problem(settings: IdentifySettings) -> str | None:
    """The first unusable setting as ``"part.key ..."``, or None: every number is
    positive except ``cavitation_limit`` (negative, gauge) and ``first_segment_min``
    (non-negative); the Savitzky-Golay order is at least 1 and the residual
    autocorrelation has at least 2 lags."""
    for part in dataclasses.fields(settings):
        obj = getattr(settings, part.name)
        for f in dataclasses.fields(obj):
            v, need = getattr(obj, f.name), _SIGNED.get(f.name, "positive")
            if isinstance(v, bool):
                continue
            ok = {"negative": v < 0, "non-negative": v >= 0, "positive": v > 0}[need]
            if f.name == "n_lags":
                ok, need = v >= 2, "at least 2"
            if not ok:
                return f"{part.name}.{f.name} must be {need}, got {v!r}"
    return None


def load_settings(path: str | Path) -> IdentifySettings:
    """Read an identification settings file (see the module docstring); one-line
    ``InputError`` naming the file and the key for a bad one."""
    src = str(path)
    settings = settings_from_dict(read_toml(path), IdentifySettings(), "identify",
                                  SETTINGS_FORMAT, src)
    problem = settings_problem(settings)
    if problem:
        raise InputError(f"{src}: {problem}")
    return settings

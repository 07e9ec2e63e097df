"""Identification pipeline: rig logs in, identified model (rig TOML) and summary out.

:func:`identify` reads the logs (:func:`pvtool.identify.readers.read_log`), preprocesses
them (:mod:`~pvtool.identify.preprocess`), runs the equation-error stage
(:mod:`~pvtool.identify.equation_error`) and the output-error stage
(:mod:`~pvtool.identify.output_error`), and validates the result on a held-out log
(:mod:`~pvtool.identify.validate`). :func:`save_model` writes the model TOML.

The model is the rig schema with the identified values: ``fluid.beta``, each identified
valve's ``deadband`` and ``K`` (over the nominal ``opening_grid``; knots not identified
keep their nominal values, raised where needed to keep the table monotone), and
``supply.Ps`` / ``supply.Pt`` set to the medians of the measured supply and tank
pressures. Valves not identified keep their nominal map and deadband.

summary.json (:attr:`IdentifyResult.summary`), SI units throughout::

    {
      "pvtool_version": str,
      "inputs": [{"path": str, "sha256": str, "role": "identification" | "validation"
                  | "nominal rig"}],
      "beta": {"value": Pa, "stderr": Pa, "nominal": Pa, "identified": bool},
      "valves": {"v1": {
          "identified": bool,
          "deadband": {"value": V, "stderr": V | null, "nominal": V, "identified": bool},
          "opening_grid": [V above the deadband],
          "K": [m^3/s/sqrt(Pa)], "K_stderr": [same | null], "K_nominal": [same],
          "knot_identified": [bool] (K[0] = 0 is exact and counted as identified),
          "knot_samples": [int] (usable samples informing each knot)}, ... "v5": {...}},
      "supply": {"Ps": Pa, "Pt": Pa, "Ps_nominal": Pa, "Pt_nominal": Pa},
      "validation": {"file": str, "horizon_s": s, "initial_state": str,
                     "n_stretches": int, "simulated_s": s, "excluded_s": s,
                     "fit_P1": %, "fit_P2": %,
                     "t": [s], "P1_meas": [Pa], "P1_sim": [Pa], "P2_meas": [Pa],
                     "P2_sim": [Pa]}   (series <= 2000 points, null where not simulated)
                    | null (no validation log),
      "equation_error": {"fit_P1": %, "fit_P2": %} (pressure-rate fit on the validation
                        log, or on the identification logs without one),
      "residual_autocorr": {"lags_s": [s], "P1": [-], "P2": [-]} | null,
      "stage1": {"beta": Pa, "deadbands": [V], "fit_head": %, "fit_rod": %},
      "stage2": {"iterations": int, "converged": bool, "samples": int,
                 "rms_P1": Pa, "rms_P2": Pa, "fit_P1": %, "fit_P2": %},
      "excitation": {"cavitation_samples": {file: int}},
      "notices": [str],
      "timing_s": {"read": s, "stage1": s, "stage2": s, "validation": s, "total": s}
    }
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvtool import __version__
from pvtool.errors import InputError
from pvtool.fileio import write_text_atomic
from pvtool.identify.continuity import stack
from pvtool.identify.equation_error import (
    KNOT_REL_STDERR_MAX,
    VALVE_SECONDS_MIN,
    equation_error,
)
from pvtool.identify.knots import fill_table
from pvtool.identify.output_error import output_error
from pvtool.identify.preprocess import Prepared, prepare
from pvtool.identify.pressure_model import PressureModel
from pvtool.identify.readers import read_log
from pvtool.identify.shooting import DB_BOUND
from pvtool.identify.summary import (
    Autocorrelation,
    EquationErrorFit,
    Estimate,
    Excitation,
    IdentificationSummary,
    InputFile,
    Stage1Summary,
    Stage2Summary,
    SupplySummary,
    Timing,
    ValveSummary,
    finite_or_none,
)
from pvtool.identify.validate import validate
from pvtool.model.params import VALVE_NAMES, Rig
from pvtool.model.rigfile import rig_to_toml, validate_rig
from pvtool.tomlfile import table_lines

Progress = Callable[[str], None]


@dataclass(frozen=True)
class IdentifyResult:
    """The identified model, the summary (schema in the module docstring) and notices."""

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


def n_progress_steps(n_logs: int, validation: bool) -> int:
    """How many times :func:`identify` calls ``progress``."""
    return n_logs + (1 if validation else 0) + 2 + (1 if validation else 0)


def identify(log_paths: Sequence[str | Path], rig: Rig, validation_path: str | Path | None,
             drop_bad_rows: bool = False, progress: Progress | None = None, *,
             rig_path: str | Path | None = None) -> IdentifyResult:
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

    Raises
    ------
    InputError
        A log breaks the format, the logs have different sample rates, or no valve is
        excited.
    """
    t_start = time.perf_counter()
    log_paths = [Path(p) for p in log_paths]
    if not log_paths:
        raise InputError("identify: give at least one identification log")
    v_range = (min(v.v_min for v in rig.valves), max(v.v_max for v in rig.valves))
    notices: list[str] = []
    preps: list[Prepared] = []

    def step(label: str) -> None:
        if progress is not None:
            progress(label)

    for path in log_paths:
        log = read_log(path, drop_bad_rows=drop_bad_rows, v_range=v_range)
        notices += [f"{path.name}: {n}" for n in log.notices]
        preps.append(prepare(log, rig))
        step(f"read {path.name}")
    val_prep = None
    if validation_path is not None:
        validation_path = Path(validation_path)
        vlog = read_log(validation_path, drop_bad_rows=drop_bad_rows, v_range=v_range)
        notices += [f"{validation_path.name}: {n}" for n in vlog.notices]
        val_prep = prepare(vlog, rig)
        step(f"read {validation_path.name}")
    for p in [*preps, *([val_prep] if val_prep is not None else [])]:
        if p.n_cavitation:
            notices.append(f"{p.path.name}: {p.n_cavitation} samples "
                           f"({100.0 * p.n_cavitation / p.n:.2g}%) with a chamber pressure "
                           "near the vapour pressure (cavitation) and their neighbours "
                           "excluded")
    t_read = time.perf_counter()

    st = stack(preps, rig)
    s1 = equation_error(st, rig)
    if not any(s1.free.valves):
        raise InputError(
            "identify: no valve is opened beyond its deadband at a varying pressure drop "
            f"for {VALVE_SECONDS_MIN} s in " + ", ".join(p.name for p in log_paths)
            + "; nothing can be identified")
    step("equation error")
    t_s1 = time.perf_counter()

    model = PressureModel(rig, preps[0].dt)
    s2, par = output_error(preps, rig, s1, model)
    step("output error")
    t_s2 = time.perf_counter()

    layout = model.layout
    beta, dbs, K_fit = layout.unpack(s2.p)
    se_p = np.sqrt(np.maximum(np.diag(s2.cov_p), 0.0))
    valves = []
    for i, v in enumerate(rig.valves):
        ident = s1.free.valves[i]
        K = fill_table(v, K_fit[i], s1.free.knots[i], ident)
        valves.append(dataclasses.replace(v, K=K, deadband=float(dbs[i]) if ident
                                          and s1.deadband_identified[i] else v.deadband))
    Ps = float(np.median(np.concatenate([p.Ps for p in preps])))
    Pt = float(np.median(np.concatenate([p.Pt for p in preps])))
    ident_rig = dataclasses.replace(
        rig, name=f"{rig.name} (identified)",
        fluid=dataclasses.replace(rig.fluid, beta=float(beta)),
        supply=dataclasses.replace(rig.supply, Ps=Ps, Pt=Pt), valves=tuple(valves))
    validate_rig(ident_rig, "identified model")

    val = None
    if val_prep is not None:
        vmodel = model if abs(val_prep.dt - model.dt) <= 1e-9 * model.dt else PressureModel(
            ident_rig, val_prep.dt)
        p_model = layout.pack(ident_rig.fluid.beta, [v.deadband for v in valves],
                              [v.K for v in valves])
        val = validate(val_prep, ident_rig, p_model, vmodel)
        step("validation")
    t_val = time.perf_counter()

    # ------------------------------------------------------------------ summary
    beta_se = float(se_p[0])
    vsum: dict[str, ValveSummary] = {}
    for i, (name, v) in enumerate(zip(VALVE_NAMES, rig.valves, strict=True)):
        ident = s1.free.valves[i]
        kid = [True] + [bool(ident and f) for f in s1.free.knots[i][1:]]
        sl = layout.knot_slice(i)
        kse = [0.0] + [float(se_p[sl][j - 1]) if kid[j] else None
                       for j in range(1, len(v.opening_grid))]
        db_ident = bool(ident and s1.deadband_identified[i])
        db_se = float(se_p[1 + i]) if db_ident else None
        vsum[name] = ValveSummary(
            identified=bool(ident),
            deadband=Estimate(value=float(valves[i].deadband), stderr=db_se,
                              nominal=float(v.deadband), identified=db_ident),
            opening_grid=tuple(float(g) for g in v.opening_grid),
            K=tuple(float(k) for k in valves[i].K),
            K_stderr=tuple(kse),
            K_nominal=tuple(float(k) for k in v.K),
            knot_identified=tuple(kid),
            knot_samples=tuple(int(c) for c in s1.knot_samples[i]),
        )
        if not ident:
            notices.append(f"{name}: not identified (not opened beyond its deadband long "
                           "enough at a real pressure drop): nominal map and deadband kept")
        else:
            missing = [j for j in range(1, len(kid)) if not kid[j]]
            if missing:
                notices.append(f"{name}: knots at "
                               + ", ".join(f"{v.opening_grid[j]:g}" for j in missing)
                               + " V above the deadband not identified (too little data): "
                               "nominal values kept (raised to stay monotone)")
            if not db_ident:
                notices.append(f"{name}: deadband not identified (too little data just "
                               "above it): nominal deadband kept")
            elif abs(dbs[i] - s1.deadbands[i]) >= DB_BOUND - 1e-6:
                notices.append(f"{name}: the output-error deadband reached its bound "
                               f"({DB_BOUND} V from the equation-error value)")
    if not s2.converged:
        notices.append("output error: Gauss-Newton stopped at its iteration limit")
    notices.append("supply.Ps and supply.Pt of the model are the medians of the measured "
                   f"supply and tank pressures ({Ps / 1e6:.4g} MPa, {Pt / 1e5:.3g} bar)")
    inputs = [InputFile(str(p), sha256_of(p), "identification") for p in log_paths]
    if validation_path is not None:
        inputs.append(InputFile(str(validation_path), sha256_of(validation_path),
                                "validation"))
    if rig_path is not None:
        inputs.append(InputFile(str(rig_path), sha256_of(rig_path), "nominal rig"))
    if val is not None:
        eq = EquationErrorFit(finite_or_none(val.eq_fit_P1), finite_or_none(val.eq_fit_P2),
                              "validation")
        acf = Autocorrelation(tuple(float(x) for x in val.lags_s),
                              tuple(float(x) for x in val.acf_P1),
                              tuple(float(x) for x in val.acf_P2))
        vsummary = val.summary(str(validation_path))
    else:
        eq = EquationErrorFit(finite_or_none(s1.fit[0]), finite_or_none(s1.fit[1]),
                              "identification")
        acf = None
        vsummary = None
    summary = IdentificationSummary(
        pvtool_version=__version__,
        inputs=tuple(inputs),
        beta=Estimate(value=float(beta), stderr=beta_se, nominal=float(rig.fluid.beta),
                      identified=bool(beta_se <= KNOT_REL_STDERR_MAX * beta)),
        valves=vsum,
        supply=SupplySummary(Ps=Ps, Pt=Pt, Ps_nominal=float(rig.supply.Ps),
                             Pt_nominal=float(rig.supply.Pt)),
        validation=vsummary,
        equation_error=eq,
        residual_autocorr=acf,
        stage1=Stage1Summary(beta=s1.beta, deadbands=tuple(s1.deadbands),
                             fit_head=finite_or_none(s1.fit[0]),
                             fit_rod=finite_or_none(s1.fit[1])),
        stage2=Stage2Summary(iterations=s2.iterations, converged=s2.converged,
                             samples=s2.n_samples, rms_P1=s2.rms[0], rms_P2=s2.rms[1],
                             fit_P1=finite_or_none(s2.fit[0]),
                             fit_P2=finite_or_none(s2.fit[1])),
        excitation=Excitation({p.path.name: p.n_cavitation for p in preps}),
        notices=tuple(notices),
        timing_s=Timing(read=t_read - t_start, stage1=t_s1 - t_read, stage2=t_s2 - t_s1,
                        validation=t_val - t_s2, total=time.perf_counter() - t_start),
    )
    return IdentifyResult(model=ident_rig, summary=summary, notices=tuple(notices))


def _toml_value(x: Any) -> Any:
    if x is None:
        return math.nan
    if isinstance(x, list):
        return [_toml_value(v) for v in x]
    return x


def provenance_date(date: str | None = None) -> str:
    """Date written into a model's provenance: ``date`` if given, else the UTC day of
    ``$SOURCE_DATE_EPOCH`` if set, else today's UTC date (``YYYY-MM-DD``; a day, not a
    time, so that reruns of the same inputs give the same bytes)."""
    if date is not None:
        return date
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch and epoch.strip().isdigit():
        return _dt.datetime.fromtimestamp(int(epoch), _dt.UTC).date().isoformat()
    return _dt.datetime.now(_dt.UTC).date().isoformat()


def model_toml(result: IdentifyResult, date: str | None = None) -> str:
    """The model TOML text: the rig tables plus ``[identification]`` and ``[provenance]``.

    ``[identification]``: ``beta_identified``, ``beta_stderr`` (Pa) and per valve
    ``[identification.valves.vN]`` with ``identified``, ``deadband_identified``,
    ``deadband_stderr`` (V),
    ``knot_identified``, ``K_stderr`` (m^3/s/sqrt(Pa)) and ``knot_samples``; ``nan`` means
    not estimated. ``[provenance]``: pvtool version, date (:func:`provenance_date`), the
    input files with their SHA-256 and the fit figures (%).
    """
    s = result.summary
    ident: dict[str, Any] = {
        "note": "standard errors sigma^2 (J^T J)^-1 of the output-error stage; nan = not "
                "estimated; values not identified are nominal",
        "beta_identified": s.beta.identified,
        "beta_stderr": s.beta.stderr,
        "valves": {},
    }
    for name, v in s.valves.items():
        ident["valves"][name] = {
            "identified": v.identified,
            "deadband_identified": v.deadband.identified,
            "deadband_stderr": _toml_value(v.deadband.stderr),
            "knot_identified": list(v.knot_identified),
            "K_stderr": _toml_value(list(v.K_stderr)),
            "knot_samples": list(v.knot_samples),
        }
    val = s.validation
    eq = s.equation_error
    prov: dict[str, Any] = {
        "pvtool_version": s.pvtool_version,
        "date": provenance_date(date),
        "inputs": [dataclasses.asdict(i) for i in s.inputs],
        "validation_file": val.file if val else "",
        "validation_fit_P1": _toml_value(val.fit_P1 if val else None),
        "validation_fit_P2": _toml_value(val.fit_P2 if val else None),
        "validation_horizon_s": _toml_value(val.horizon_s if val else None),
        "equation_error_fit_P1": _toml_value(eq.fit_P1 if eq else None),
        "equation_error_fit_P2": _toml_value(eq.fit_P2 if eq else None),
    }
    extra = ["# Identification results and provenance (ignored when the model is loaded)"]
    extra += table_lines("identification", ident)
    extra += table_lines("provenance", prov)
    return rig_to_toml(result.model, extra="\n".join(extra))


def save_model(result: IdentifyResult, path: str | Path, *, force: bool = True,
               date: str | None = None) -> None:
    """Write the identified model TOML (see :func:`model_toml`) atomically; ``date`` pins
    the provenance date (see :func:`provenance_date`)."""
    write_text_atomic(path, model_toml(result, date), force=force)

"""The identified model file: the rig TOML of the identified values plus
``[identification]`` (what was identified, standard errors and statuses) and
``[provenance]`` (version, date, inputs, fit figures)."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pvtool.errors import InputError
from pvtool.fileio import write_text_atomic
from pvtool.model.rigfile import rig_to_toml
from pvtool.tomlfile import read_toml, table_lines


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


def _estimate_keys(name: str, e: Any) -> dict[str, Any]:
    """``[identification]`` keys of a scalar estimate ``e`` (beta, alpha0): ``NAME_identified``,
    ``NAME_stderr``, ``NAME_status``, ``NAME_ci95``."""
    return {f"{name}_identified": e.identified, f"{name}_stderr": _toml_value(e.stderr),
            f"{name}_status": e.status, f"{name}_ci95": _toml_value(list(e.ci95 or (None, None)))}


def model_toml(result: Any, date: str | None = None) -> str:
    """The model TOML text: the rig tables plus ``[identification]`` and ``[provenance]``.

    ``result`` is a :class:`~pvtool.identify.pipeline.IdentifyResult`.
    ``[identification]``: ``beta_identified``, ``beta_stderr`` (Pa), ``beta_status``, the
    same of alpha0 (``alpha0_stderr`` -, the entrained air) and
    per valve ``[identification.valves.vN]`` with ``identified``, ``deadband_identified``,
    ``deadband_stderr`` (V), ``deadband_status``, ``knot_identified``, ``K_stderr``
    (m^3/s/sqrt(Pa)), ``K_status``, ``knot_samples`` and the 95 % intervals
    ``beta_ci95``, ``alpha0_ci95``, ``deadband_ci95``, ``K_ci95_low``/``K_ci95_high`` (read back by
    :func:`load_identification`); ``nan`` means not estimated, a
    status ``at bound`` or ``not determined`` means the value has no standard error,
    ``from stage 1`` a value stage 2 kept at its stage-1 value, with stage 1's standard
    error (scaled, :func:`~pvtool.identify.uncertainty.stage1.discrepancy_scale`), ``nominal`` a
    deadband stage 1 left at its nominal value, with the design
    range's (:data:`pvtool.identify.parameters.STATUSES`; ``""`` for a knot not identified).
    ``[provenance]``: pvtool version, date (:func:`provenance_date`), the
    input files with their SHA-256 and the fit figures (%).
    """
    s = result.summary
    ident: dict[str, Any] = {
        "note": "standard errors of the output-error stage, robust to correlated residuals "
                "(HAC sandwich over the shooting intervals); *_ci95: 95 % "
                "intervals value +- 1.96 SE; nan = not estimated (status: at bound or not "
                "determined); status from stage 1 / nominal: SE of stage 1 (its covariance "
                f"x {s.stage2.stage1_cov_scale if s.stage2 else 1.0:.3g}, from its "
                "discrepancy with stage 2) / of the design range (a value stage 2 kept); "
                "knot SEs include the grid term (the tables' curvature between knots); "
                "values not identified are nominal",
        **_estimate_keys("beta", s.beta),
        "valves": {},
    }
    if s.alpha0 is not None:
        ident |= _estimate_keys("alpha0", s.alpha0)
    for name, v in s.valves.items():
        ident["valves"][name] = {
            "identified": v.identified,
            "deadband_identified": v.deadband.identified,
            "deadband_stderr": _toml_value(v.deadband.stderr),
            "deadband_status": v.deadband.status,
            "knot_identified": list(v.knot_identified),
            "K_stderr": _toml_value(list(v.K_stderr)),
            "K_status": [st or "" for st in v.K_status],
            "knot_samples": list(v.knot_samples),
            "deadband_ci95": _toml_value(list(v.deadband.ci95 or (None, None))),
            "K_ci95_low": _toml_value(list(v.K_ci95_low)),
            "K_ci95_high": _toml_value(list(v.K_ci95_high)),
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


def save_model(result: Any, path: str | Path, *, force: bool = True,
               date: str | None = None) -> None:
    """Write the identified model TOML (see :func:`model_toml`) atomically; ``date`` pins
    the provenance date (see :func:`provenance_date`)."""
    write_text_atomic(path, model_toml(result, date), force=force)


@dataclass(frozen=True)
class ValveIdentification:
    """``[identification.valves.vN]`` of a model file (see :func:`model_toml`; None
    for ``nan``: not estimated; intervals None/empty in files written before them)."""

    identified: bool
    deadband_identified: bool
    deadband_stderr: float | None
    deadband_status: str
    deadband_ci95: tuple[float, float] | None
    knot_identified: tuple[bool, ...]
    K_stderr: tuple[float | None, ...]
    K_status: tuple[str, ...]
    knot_samples: tuple[int, ...]
    K_ci95_low: tuple[float | None, ...] = ()
    K_ci95_high: tuple[float | None, ...] = ()


@dataclass(frozen=True)
class ModelIdentification:
    """``[identification]`` of a model file: whether beta was identified, its standard
    error (Pa), status and 95 % interval, the valves by name, and of alpha0 the same
    (False, None, "" and None in a file written before the air was identified)."""

    beta_identified: bool
    beta_stderr: float | None
    beta_status: str
    beta_ci95: tuple[float, float] | None
    valves: dict[str, ValveIdentification]
    alpha0_identified: bool = False
    alpha0_stderr: float | None = None
    alpha0_status: str = ""
    alpha0_ci95: tuple[float, float] | None = None


def _num(src: str, where: str, x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise InputError(f"{src}: key '{where}' must be a number, got {x!r}")
    return None if math.isnan(x) else float(x)


def _get(src: str, d: dict, name: str, where: str, kind: type | None = None) -> Any:
    if name not in d:
        raise InputError(f"{src}: missing key '{where}.{name}'")
    if kind is not None and not isinstance(d[name], kind):
        raise InputError(f"{src}: key '{where}.{name}' must be a {kind.__name__}")
    return d[name]


def _nums(src: str, d: dict, name: str, where: str, optional: bool = False
          ) -> tuple[float | None, ...]:
    if optional and name not in d:
        return ()
    return tuple(_num(src, f"{where}.{name}", x) for x in _get(src, d, name, where, list))


def _pair(src: str, d: dict, name: str, where: str) -> tuple[float, float] | None:
    if name not in d:
        return None
    v = _nums(src, d, name, where)
    if len(v) != 2:
        raise InputError(f"{src}: key '{where}.{name}' must be [low, high]")
    return None if v[0] is None or v[1] is None else (v[0], v[1])


def load_identification(path: str | Path) -> ModelIdentification | None:
    """The ``[identification]`` table of a model file written by :func:`model_toml`, or
    None for a plain rig file without it; one-line ``InputError`` naming the key."""
    src = str(path)
    doc = read_toml(path).get("identification")
    if doc is None:
        return None
    w = "identification"
    valves = {}
    for name, v in _get(src, doc, "valves", w, dict).items():
        vw = f"{w}.valves.{name}"
        if not isinstance(v, dict):
            raise InputError(f"{src}: key '{vw}' must be a table")
        valves[name] = ValveIdentification(
            identified=_get(src, v, "identified", vw, bool),
            deadband_identified=_get(src, v, "deadband_identified", vw, bool),
            deadband_stderr=_num(src, f"{vw}.deadband_stderr",
                                 _get(src, v, "deadband_stderr", vw)),
            deadband_status=_get(src, v, "deadband_status", vw, str),
            deadband_ci95=_pair(src, v, "deadband_ci95", vw),
            knot_identified=tuple(_get(src, v, "knot_identified", vw, list)),
            K_stderr=_nums(src, v, "K_stderr", vw),
            K_status=tuple(_get(src, v, "K_status", vw, list)),
            knot_samples=tuple(int(x) for x in _get(src, v, "knot_samples", vw, list)),
            K_ci95_low=_nums(src, v, "K_ci95_low", vw, optional=True),
            K_ci95_high=_nums(src, v, "K_ci95_high", vw, optional=True))
    return ModelIdentification(
        beta_identified=_get(src, doc, "beta_identified", w, bool),
        beta_stderr=_num(src, f"{w}.beta_stderr", _get(src, doc, "beta_stderr", w)),
        beta_status=_get(src, doc, "beta_status", w, str),
        beta_ci95=_pair(src, doc, "beta_ci95", w), valves=valves,
        **({} if "alpha0_status" not in doc else {
            "alpha0_identified": bool(_get(src, doc, "alpha0_identified", w, bool))
            if "alpha0_identified" in doc else False,
            "alpha0_stderr": _num(src, f"{w}.alpha0_stderr", _get(src, doc, "alpha0_stderr", w)),
            "alpha0_status": _get(src, doc, "alpha0_status", w, str),
            "alpha0_ci95": _pair(src, doc, "alpha0_ci95", w)}))

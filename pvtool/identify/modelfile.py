"""The identified model file: the rig TOML of the identified values plus
``[identification]`` (what was identified, standard errors and statuses) and
``[provenance]`` (version, date, inputs, fit figures)."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
from pathlib import Path
from typing import Any

from pvtool.fileio import write_text_atomic
from pvtool.model.rigfile import rig_to_toml
from pvtool.tomlfile import table_lines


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


def model_toml(result: Any, date: str | None = None) -> str:
    """The model TOML text: the rig tables plus ``[identification]`` and ``[provenance]``.

    ``result`` is a :class:`~pvtool.identify.pipeline.IdentifyResult`.
    ``[identification]``: ``beta_identified``, ``beta_stderr`` (Pa), ``beta_status`` and
    per valve ``[identification.valves.vN]`` with ``identified``, ``deadband_identified``,
    ``deadband_stderr`` (V), ``deadband_status``, ``knot_identified``, ``K_stderr``
    (m^3/s/sqrt(Pa)), ``K_status`` and ``knot_samples``; ``nan`` means not estimated, a
    status ``at bound`` or ``not determined`` means the value has no standard error
    (:mod:`pvtool.identify.summary`; ``""`` for a knot not identified).
    ``[provenance]``: pvtool version, date (:func:`provenance_date`), the
    input files with their SHA-256 and the fit figures (%).
    """
    s = result.summary
    ident: dict[str, Any] = {
        "note": "standard errors sigma^2 (J^T J)^-1 of the output-error stage; nan = not "
                "estimated (status: at bound or not determined); values not identified "
                "are nominal",
        "beta_identified": s.beta.identified,
        "beta_stderr": _toml_value(s.beta.stderr),
        "beta_status": s.beta.status,
        "valves": {},
    }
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

"""``pvtool export``: an identified model's tables, deadbands, bulk modulus and their
uncertainties as a MATLAB ``.mat`` file or CSV, for MATLAB/Simulink users.

* ``--format mat``: one struct ``pvtool_model`` (:func:`scipy.io.savemat`) with the bulk
  modulus and the supply, and a struct per valve (``pvtool_model.v1`` ... ``v5``) with its
  deadband, table (``opening_grid``, ``command`` = deadband + opening, ``K``) and every
  field of the model file's ``[identification]`` record of it
  (:class:`~pvtool.identify.results.modelfile.ValveIdentification`: standard errors and the
  95 % intervals robust to correlated residuals, ``*_ci95_low`` / ``*_ci95_high``); each
  struct has a ``units`` struct naming the SI unit of every field. ``nan``: not
  estimated (or a model file written before the intervals).
* ``--format csv``: one row per valve and table knot, the same fields as columns (unit in
  the column name), the bulk modulus and supply in ``#`` comment lines above the header
  (``pandas.read_csv(path, comment="#")``).

* ``--format flowmap``: the steady-state flow surfaces Q(dP, command) of the five valves
  (the model's orifice law, Eq. (5), ``K(command) sqrt(dP)`` with the laminar
  transition below ``dPt``) as CSV, one row per valve, command and pressure drop:
  commands every :data:`COMMAND_STEP` V over the valve range, the pressure drops of
  :data:`FLOWMAP_DP` up to the model's supply pressure (``pivot`` it for a 2-D lookup
  table).

The default output is the model path with ``.mat`` / ``.csv`` / ``.flowmap.csv``.
"""

from __future__ import annotations

import csv
import io
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvtool.commands import Output
from pvtool.errors import InputError
from pvtool.fileio import atomic_path, check_outputs, write_text_atomic
from pvtool.identify.results.modelfile import (
    ModelIdentification,
    ValveIdentification,
    load_identification,
)
from pvtool.model.params import VALVE_NAMES, Rig
from pvtool.model.rigfile import load_rig
from pvtool.model.valves import orifice_flow

FORMATS = ("mat", "csv", "flowmap")
#: Command spacing of the flow-map CSV, V.
COMMAND_STEP = 0.25
#: Pressure drops of the flow-map CSV, Pa (those below the model's supply pressure, and
#: the supply pressure itself).
FLOWMAP_DP = (0.0, 5.0e4, 1.0e5, 2.0e5, 5.0e5, 1.0e6, 2.0e6, 3.0e6, 4.0e6, 5.0e6, 6.0e6,
              8.0e6, 1.0e7, 1.5e7, 2.0e7, 2.5e7, 3.0e7)
K_UNIT = "m^3/s/sqrt(Pa)"
#: Unit of a field by the quantity its name starts with (``K_stderr`` -> ``K``).
_UNITS = {"K": K_UNIT, "deadband": "V", "opening": "V", "command": "V", "v": "V",
          "beta": "Pa", "alpha0": "-", "n_air": "-", "Ps": "Pa", "Pt": "Pa", "dPt": "Pa",
          "knot": "-"}


@dataclass(frozen=True)
class ExportOptions:
    """Inputs of ``pvtool export``: the model file, the format (:data:`FORMATS`), the
    output path (None: the model path with the format's suffix) and whether to replace
    an existing output."""

    model: Path
    format: str
    out: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class ExportOutcome:
    """The path written and the text to print."""

    path: Path
    output: Output


def _unit(name: str, value: Any) -> str:
    if isinstance(value, bool | str) or name.endswith(("_identified", "_status")):
        return "-"
    if name == "knot_samples":
        return "samples"
    return _UNITS.get(name.split("_")[0], "-")


def _num(x: Any) -> Any:
    """None (not estimated) as nan, tuples as arrays."""
    if isinstance(x, tuple):
        if x and isinstance(x[0], str):
            return np.array(x, dtype=object)  # a cell array in MATLAB
        return np.array([_num(v) for v in x])
    return float("nan") if x is None else x


def _record(d: dict[str, Any], n_knots: int = 0) -> dict[str, Any]:
    """An identification record's fields for export: intervals (low, high) as two
    scalar fields ``*_low`` / ``*_high``, per-knot interval lists missing from older
    files as nan per knot."""
    out: dict[str, Any] = {}
    for k, x in d.items():
        if k.endswith("_ci95"):
            low, high = x if x is not None else (None, None)
            out[f"{k}_low"], out[f"{k}_high"] = _num(low), _num(high)
        elif k.startswith("K_ci95") and not x:
            out[k] = np.full(n_knots, np.nan)
        else:
            out[k] = _num(x)
    return out


def valve_fields(rig: Rig, u: ValveIdentification, i: int) -> dict[str, Any]:
    """Valve ``i``'s exported fields (SI units): deadband, table and the identification
    record ``u``, in that order."""
    v = rig.valves[i]
    grid = np.asarray(v.opening_grid, dtype=float)
    out: dict[str, Any] = {"deadband": v.deadband, "v_min": v.v_min, "v_max": v.v_max,
                           "opening_grid": grid, "command": v.deadband + grid,
                           "K": np.asarray(v.K, dtype=float)}
    out.update(_record(asdict(u), len(grid)))
    return out


def model_fields(rig: Rig, unc: ModelIdentification) -> dict[str, Any]:
    """The model's scalar fields: bulk modulus and entrained air with their records, supply,
    laminar limit."""
    out: dict[str, Any] = {"beta": rig.fluid.beta, "alpha0": rig.fluid.alpha0,
                           "n_air": rig.fluid.n_air}
    out.update(_record({k: x for k, x in asdict(unc).items() if k != "valves"}))
    out.update({"Ps": rig.supply.Ps, "Pt": rig.supply.Pt, "dPt": rig.dPt})
    return out


def load_identified_model(path: Path) -> tuple[Rig, ModelIdentification,
                                               tuple[ValveIdentification, ...]]:
    """The rig of a model file written by ``pvtool identify``, its ``[identification]``
    table and that table's record of each valve in :data:`VALVE_NAMES` order; one-line
    InputError naming the file and the table otherwise."""
    rig = load_rig(path)
    unc = load_identification(path)
    if unc is None:
        raise InputError(f"{path}: no [identification] table: not a model written by "
                         "pvtool identify")
    missing = [n for n in VALVE_NAMES if n not in unc.valves]
    if missing:
        raise InputError(f"{path}: missing table [identification.valves.{missing[0]}]")
    return rig, unc, tuple(unc.valves[n] for n in VALVE_NAMES)


def _mat(rig: Rig, unc: ModelIdentification, valves: tuple[ValveIdentification, ...],
         path: Path) -> None:
    from scipy.io import savemat

    top = model_fields(rig, unc)
    struct: dict[str, Any] = {**top, "units": {k: _unit(k, x) for k, x in top.items()}}
    for i, name in enumerate(VALVE_NAMES):
        vf = valve_fields(rig, valves[i], i)
        struct[name] = {**vf, "units": {k: _unit(k, x) for k, x in vf.items()}}
    with atomic_path(path, force=True) as tmp, open(tmp, "wb") as fh:
        savemat(fh, {"pvtool_model": struct}, oned_as="column")


def _csv_text(rig: Rig, unc: ModelIdentification, valves: tuple[ValveIdentification, ...],
              source: Path) -> str:
    buf = io.StringIO()
    buf.write(f"# pvtool model export of {source}\n")
    for k, x in model_fields(rig, unc).items():
        buf.write(f"# {k} [{_unit(k, x)}] = {x}\n")
    rows, header = [], None
    for i, name in enumerate(VALVE_NAMES):
        vf = valve_fields(rig, valves[i], i)
        scalars = {k: x for k, x in vf.items() if np.ndim(x) == 0 and not isinstance(x, list)}
        per_knot = {k: x for k, x in vf.items() if k not in scalars}
        cols = ["valve", "knot", *[f"{k} [{_unit(k, x)}]" for k, x in per_knot.items()],
                *[f"{k} [{_unit(k, x)}]" for k, x in scalars.items()]]
        header = header or cols
        for j in range(len(vf["opening_grid"])):
            rows.append([name, j, *[x[j] for x in per_knot.values()], *scalars.values()])
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([[repr(float(x)) if isinstance(x, float | np.floating) else x
                       for x in r] for r in rows])
    return buf.getvalue()


def flowmap_csv_text(rig: Rig, source: Path) -> str:
    """The flow-map CSV (see the module docstring) of ``rig``."""
    Ps = rig.supply.Ps
    dps = np.array([d for d in FLOWMAP_DP if d < Ps] + [Ps])
    lines = [f"# pvtool steady-state flow map of {source}: Q = K(command) sqrt(dP) "
             f"(laminar below dPt = {rig.dPt} Pa), Eq. (5)",
             "valve,command [V],dP [Pa],Q [m^3/s]"]
    for name, v in zip(VALVE_NAMES, rig.valves, strict=True):
        n = int(round((v.v_max - v.v_min) / COMMAND_STEP))
        for u in np.linspace(v.v_min, v.v_max, n + 1).tolist():
            Q = np.asarray(orifice_flow(dps, u, v, rig.dPt), dtype=float)
            lines += [f"{name},{u!r},{d!r},{q!r}" for d, q in zip(dps.tolist(), Q.tolist(),
                                                                  strict=True)]
    return "\n".join(lines) + "\n"


def run_export(opts: ExportOptions) -> ExportOutcome:
    """Write the model ``opts.model`` as ``opts.format`` (see the module docstring)."""
    if opts.format not in FORMATS:
        raise InputError(f"--format {opts.format!r}: expected one of {', '.join(FORMATS)}")
    rig, unc, valves = load_identified_model(opts.model)
    suffix = {"flowmap": ".flowmap.csv"}.get(opts.format, f".{opts.format}")
    out = opts.out or opts.model.with_suffix(suffix)
    check_outputs([out], [opts.model], opts.force)
    if opts.format == "mat":
        _mat(rig, unc, valves, out)
    elif opts.format == "csv":
        write_text_atomic(out, _csv_text(rig, unc, valves, opts.model), force=True)
    else:
        write_text_atomic(out, flowmap_csv_text(rig, opts.model), force=True)
    what = {"mat": "struct pvtool_model", "csv": "one row per valve and knot",
            "flowmap": "Q(dP, command), one row per valve, command and dP"}[opts.format]
    return ExportOutcome(out, Output([f"wrote {out} ({what}; SI units)"]))

"""``pvtool export``: an identified model's tables, deadbands, bulk modulus and their
uncertainties as a MATLAB ``.mat`` file or CSV, for MATLAB/Simulink users (the fields:
:mod:`~pvtool.commands.exportfields`).

* ``--format mat``: one struct ``pvtool_model`` (:func:`scipy.io.savemat`) with the bulk
  modulus and the supply, and a struct per valve (``pvtool_model.v1`` ... ``v5``) with its
  deadband, table (``opening_grid``, ``command`` = deadband + opening, ``K``, reaching
  ``v_max``: the last knot's value held, status ``held``) and every field of the model
  file's ``[identification]`` record of it
  (:class:`~pvtool.identify.results.modelfile.ValveIdentification`: standard errors and the
  95 % intervals robust to correlated residuals, ``*_ci95_low`` / ``*_ci95_high``; flags
  as logicals; a knot not identified has the status ``not identified``); the rig's
  ``geometry``, ``cylinder``, ``arm``, ``valve_dynamics`` and ``conventional`` valve; the
  ``provenance`` (pvtool version, export date, the model file and the logs it was
  identified from with their SHA-256, the identification's date). Each struct has a
  ``units`` struct naming the SI unit of every field. ``nan``: not estimated (or a model
  file written before the intervals).
* ``--format csv``: one row per valve and table knot, the same fields as columns (unit in
  the column name), then the conventional valve's rows; the provenance, the bulk modulus,
  the supply and the rig tables in ``#`` comment lines above the header
  (``pandas.read_csv(path, comment="#")``).
* ``--format flowmap``: the steady-state flow surfaces Q(dP, command) of the five valves
  (the model's orifice law, Eq. (5), ``K(command) sqrt(dP)`` with the laminar
  transition below ``dPt``) as CSV, one row per valve, command and pressure drop:
  commands every :data:`COMMAND_STEP` V over the valve range, the pressure drops of
  :data:`FLOWMAP_DP` up to the model's supply pressure (``pivot`` it for a 2-D lookup
  table); the provenance in ``#`` lines.

The default output is the model path with ``.mat`` / ``.csv`` / ``.flowmap.csv``;
``--out -`` writes csv and flowmap to standard output.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvtool.commands import Output
from pvtool.commands.exportfields import (
    EXTRAPOLATION,
    model_fields,
    provenance,
    rig_tables,
    unit_of,
    valve_fields,
)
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
#: The output path meaning standard output (the text formats only).
STDOUT = Path("-")


@dataclass(frozen=True)
class ExportOptions:
    """Inputs of ``pvtool export``: the model file, the format (:data:`FORMATS`), the
    output path (None: the model path with the format's suffix; :data:`STDOUT`: standard
    output, csv and flowmap) and whether to replace an existing output."""

    model: Path
    format: str
    out: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class ExportOutcome:
    """The path written (:data:`STDOUT` for standard output) and the text to print."""

    path: Path
    output: Output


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
         path: Path, prov: dict[str, Any]) -> None:
    from scipy.io import savemat

    top = model_fields(rig, unc)
    struct: dict[str, Any] = {**top, "units": {k: unit_of(k, x) for k, x in top.items()},
                              "table_extrapolation": EXTRAPOLATION}
    for i, name in enumerate(VALVE_NAMES):
        vf = valve_fields(rig, valves[i], i)
        struct[name] = {**vf, "units": {k: unit_of(k, x) for k, x in vf.items()}}
    for name, (values, units) in rig_tables(rig).items():
        struct[name] = {**values, "units": units}
    struct["provenance"] = {k: np.array(x, dtype=object) if isinstance(x, list) else x
                            for k, x in prov.items()}
    with atomic_path(path, force=True) as tmp, open(tmp, "wb") as fh:
        savemat(fh, {"pvtool_model": struct}, oned_as="column")


def _comments(prov: dict[str, Any], what: str) -> list[str]:
    """The ``#`` lines of a CSV export: what it is and its provenance."""
    lines = [f"# pvtool {prov['pvtool_version']} {what} of {prov['model_file']} (sha256 "
             f"{prov['model_sha256']}), exported {prov['exported']}; identified "
             f"{prov['identified']} with pvtool {prov['identified_with']}"]
    lines += [f"# input {role} {file} sha256 {sha}" for file, sha, role in
              zip(prov["files"], prov["sha256"], prov["roles"], strict=True)]
    return lines


def _cell(x: Any) -> Any:
    if isinstance(x, bool | np.bool_):
        return "true" if x else "false"
    return repr(float(x)) if isinstance(x, float | np.floating) else x


def _csv_text(rig: Rig, unc: ModelIdentification, valves: tuple[ValveIdentification, ...],
              prov: dict[str, Any]) -> str:
    buf = io.StringIO()
    lines = _comments(prov, "model export")
    lines += [f"# {k} [{unit_of(k, x)}] = {_cell(np.asarray(x).item())}"
              for k, x in model_fields(rig, unc).items()]
    lines.append(f"# table_extrapolation = {EXTRAPOLATION}")
    tables = rig_tables(rig)
    for name, (values, units) in tables.items():
        lines += [f"# {name}.{k} [{units.get(k, '-')}] = {_cell(x)}"
                  for k, x in values.items() if np.ndim(x) == 0]
    buf.write("\n".join(lines) + "\n")
    rows, header = [], {"valve": None, "knot": None}
    for i, name in enumerate(VALVE_NAMES):
        vf = valve_fields(rig, valves[i], i)
        n = len(vf["opening_grid"])
        for j in range(n):
            row = {"valve": name, "knot": j}
            for k, x in vf.items():
                col = f"{k} [{unit_of(k, x)}]"
                header.setdefault(col, None)
                row[col] = _cell(x[j] if np.ndim(x) == 1 and len(x) == n else x)
            rows.append(row)
    conv, units = tables["conventional"]
    for j in range(len(conv["K"])):
        row = {"valve": "conventional", "knot": j}
        for k in ("opening_grid", "command", "K", "deadband", "v_max"):
            col = f"{k} [{units.get(k, '-')}]"
            row[col] = _cell(conv[k][j] if np.ndim(conv[k]) else conv[k])
        rows.append(row)
    writer = csv.DictWriter(buf, fieldnames=list(header), restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def flowmap_csv_text(rig: Rig, source: Path, prov: dict[str, Any] | None = None) -> str:
    """The flow-map CSV (see the module docstring) of ``rig`` (``prov``: the provenance
    of :func:`~pvtool.commands.exportfields.provenance`, in ``#`` lines)."""
    Ps = rig.supply.Ps
    dps = np.array([d for d in FLOWMAP_DP if d < Ps] + [Ps])
    lines = [f"# pvtool steady-state flow map of {source}: Q = K(command) sqrt(dP) "
             f"(laminar below dPt = {rig.dPt} Pa), Eq. (5)"]
    lines += _comments(prov, "flow map")[1:] if prov else []
    lines.append("valve,command [V],dP [Pa],Q [m^3/s]")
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
    to_stdout = opts.out == STDOUT
    if to_stdout and opts.format == "mat":
        raise InputError("--out -: a .mat file is binary, not for standard output; give "
                         "a file name (or --format csv)")
    rig, unc, valves = load_identified_model(opts.model)
    suffix = {"flowmap": ".flowmap.csv"}.get(opts.format, f".{opts.format}")
    out = opts.out or opts.model.with_suffix(suffix)
    if not to_stdout:
        check_outputs([out], [opts.model], opts.force)
    prov = provenance(opts.model)
    if opts.format == "mat":
        _mat(rig, unc, valves, out, prov)
        text = None
    elif opts.format == "csv":
        text = _csv_text(rig, unc, valves, prov)
    else:
        text = flowmap_csv_text(rig, opts.model, prov)
    what = {"mat": "struct pvtool_model", "csv": "one row per valve and knot",
            "flowmap": "Q(dP, command), one row per valve, command and dP"}[opts.format]
    if to_stdout:
        return ExportOutcome(out, Output(notices=[f"wrote {opts.format} to standard "
                                                  f"output ({what}; SI units)"], data=text))
    if text is not None:
        write_text_atomic(out, text, force=True)
    return ExportOutcome(out, Output([f"wrote {out} ({what}; SI units)"]))

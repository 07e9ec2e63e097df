"""The fields ``pvtool export`` writes (:mod:`pvtool.commands.export`): an identified
model's valves with their identification records, its scalars, the rig tables (geometry,
cylinder, arm, valve dynamics, the conventional valve) and the provenance, each with its
SI unit.

Each valve's table reaches ``v_max``: beyond its last knot the model holds K (flat,
:func:`pvtool.model.valves.flow_gain`), so where the last knot's command (deadband +
8 V on the nominal grid) is below ``v_max`` one row is added at ``v_max`` with the last
knot's value held, status :data:`HELD`; ``interp1(command, K, u, 'linear', 0)`` is then
the model's K over the whole command range (0 below the deadband). A knot not identified
has the status :data:`NOT_IDENTIFIED` (the model file writes ``""``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from pvtool import __version__
from pvtool.fileio import file_sha256
from pvtool.identify.results.modelfile import (
    ModelIdentification,
    ValveIdentification,
    provenance_date,
)
from pvtool.model.params import Rig
from pvtool.tomlfile import read_toml

K_UNIT = "m^3/s/sqrt(Pa)"
#: Status of a table row added at v_max: the last knot's value held (the model's rule).
HELD = "held"
#: Status of a knot the identification did not identify (nominal value kept).
NOT_IDENTIFIED = "not identified"
#: What the export's metadata says of the tables beyond their last knot.
EXTRAPOLATION = ("K beyond the last knot is that knot's value held, as the model does "
                 "(flat beyond the last point): a last row at v_max, status 'held', makes "
                 "interp1(command, K, u, 'linear', 0) the model's K from the deadband to "
                 "v_max (0 below the deadband)")
#: Unit of a field by the quantity its name starts with (``K_stderr`` -> ``K``).
_UNITS = {"K": K_UNIT, "deadband": "V", "opening": "V", "command": "V", "v": "V",
          "beta": "Pa", "alpha0": "-", "n_air": "-", "Ps": "Pa", "Pt": "Pa", "dPt": "Pa",
          "knot": "-"}
#: Flags of the records: exported as logicals.
_FLAGS = ("identified", "deadband_identified", "knot_identified", "beta_identified",
          "alpha0_identified")
#: The rig tables exported besides the model: geometry and mechanics, and the baseline.
RIG_TABLES = ("geometry", "cylinder", "arm", "valve_dynamics", "conventional")


def unit_of(name: str, value: Any) -> str:
    """The SI unit of an exported field."""
    if isinstance(value, bool | str | np.bool_) or name.endswith(("_identified", "_status")) \
            or name == "identified" or (isinstance(value, np.ndarray) and value.dtype.kind
                                        in "bO"):
        return "-"
    if name == "knot_samples":
        return "samples"
    return _UNITS.get(name.split("_")[0], "-")


def _num(x: Any) -> Any:
    """None (not estimated) as nan, tuples as arrays (text as a cell array)."""
    if isinstance(x, tuple):
        if x and isinstance(x[0], str):
            return np.array(x, dtype=object)
        return np.array([_num(v) for v in x])
    return float("nan") if x is None else x


def _record(d: dict[str, Any], n_knots: int = 0) -> dict[str, Any]:
    """An identification record's fields: intervals (low, high) as ``*_low`` /
    ``*_high``, per-knot interval lists missing from older files as nan per knot, flags
    as logicals, knots not identified with their status word."""
    out: dict[str, Any] = {}
    for k, x in d.items():
        if k.endswith("_ci95"):
            low, high = x if x is not None else (None, None)
            out[f"{k}_low"], out[f"{k}_high"] = _num(low), _num(high)
        elif k.startswith("K_ci95") and not x:
            out[k] = np.full(n_knots, np.nan)
        elif k in _FLAGS:
            out[k] = np.asarray(x, dtype=bool)
        elif k == "K_status":
            out[k] = np.array([s or NOT_IDENTIFIED for s in x], dtype=object)
        else:
            out[k] = _num(x)
    return out


def _held(values: Any, extra: Any) -> Any:
    return np.append(np.asarray(values), extra)


def valve_fields(rig: Rig, u: ValveIdentification, i: int) -> dict[str, Any]:
    """Valve ``i``'s exported fields (SI units): deadband, table (to ``v_max``, module
    docstring) and the identification record ``u``."""
    v = rig.valves[i]
    grid = np.asarray(v.opening_grid, dtype=float)
    out: dict[str, Any] = {"deadband": v.deadband, "v_min": v.v_min, "v_max": v.v_max,
                           "opening_grid": grid, "command": v.deadband + grid,
                           "K": np.asarray(v.K, dtype=float)}
    out.update(_record(asdict(u), len(grid)))
    if v.deadband + grid[-1] < v.v_max:
        per_knot = [k for k, x in out.items() if np.ndim(x) == 1 and len(x) == len(grid)]
        for k in per_knot:
            last = out[k][-1]
            out[k] = _held(out[k], {"K_status": HELD, "knot_samples": 0}.get(k, last))
        out["opening_grid"][-1] = v.v_max - v.deadband
        out["command"][-1] = v.v_max
    return out


def model_fields(rig: Rig, unc: ModelIdentification) -> dict[str, Any]:
    """The model's scalar fields: bulk modulus and entrained air with their records
    (``alpha0_identified`` beside ``beta_identified``), supply, laminar limit."""
    out: dict[str, Any] = {"beta": rig.fluid.beta, "alpha0": rig.fluid.alpha0,
                           "n_air": rig.fluid.n_air}
    record = {k: x for k, x in asdict(unc).items() if k != "valves"}
    order = [k for k in record if k.startswith("beta")] + \
        [k for k in record if k.startswith("alpha0")]
    out.update(_record({k: record[k] for k in order}))
    out.update({"Ps": rig.supply.Ps, "Pt": rig.supply.Pt, "dPt": rig.dPt})
    return out


def rig_tables(rig: Rig) -> dict[str, tuple[dict[str, Any], dict[str, str]]]:
    """The rig tables of :data:`RIG_TABLES`: each its fields and their units (the rig
    schema's); the conventional valve's table reaching ``v_max`` as the valves' do."""
    out = {}
    for name in RIG_TABLES:
        table = getattr(rig, name)
        values = {f.name: getattr(table, f.name) for f in dataclasses.fields(table)}
        units = {f.name: f.metadata.get("unit", "-") or "-" for f in dataclasses.fields(table)}
        if name == "conventional":
            grid, K = list(table.opening_grid), list(table.K)
            if table.deadband + grid[-1] < table.v_max:
                grid, K = grid + [table.v_max - table.deadband], K + [K[-1]]
            values.update(opening_grid=np.array(grid), K=np.array(K),
                          command=table.deadband + np.array(grid))
            units["command"] = "V"
        out[name] = ({k: np.asarray(x, dtype=float) if isinstance(x, tuple) else x
                      for k, x in values.items()}, units)
    return out


def provenance(model: Path) -> dict[str, Any]:
    """Where the export comes from: this pvtool's version and the export date, the model
    file with its SHA-256, the pvtool version and date of the identification, and the
    files it read (the logs first) with their SHA-256 and roles."""
    prov = read_toml(model).get("provenance", {})
    inputs = [i for i in prov.get("inputs", []) if isinstance(i, dict)]
    return {"pvtool_version": __version__, "exported": provenance_date(),
            "model_file": str(model), "model_sha256": file_sha256(model),
            "identified_with": str(prov.get("pvtool_version", "")),
            "identified": str(prov.get("date", "")),
            "files": [str(i.get("path", "")) for i in inputs],
            "sha256": [str(i.get("sha256", "")) for i in inputs],
            "roles": [str(i.get("role", "")) for i in inputs]}

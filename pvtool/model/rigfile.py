"""Rig and model files: reading, checking and writing the TOML of a :class:`Rig`.

The TOML layout mirrors the dataclasses of :mod:`pvtool.model.params`: one table per part
(``[cylinder]``, ``[geometry]``, ``[arm]``, ``[fluid]``, ``[supply]``,
``[valve_dynamics]``, ``[valves.v1]`` .. ``[valves.v5]``, ``[conventional]``,
``[check_valves]``, ``[friction]``, ``[sensors]``) plus ``[rig]`` with the name, the
orifice regularisation ``dPt`` and the file layout version ``format``.
``[check_valves]``, ``[friction]`` and ``[sensors]`` are optional: files written before
they existed load with the defaults of their dataclasses.
:func:`save_rig` writes each field's unit as a comment; :func:`load_rig` reads it back
exactly. Every problem is an ``InputError`` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from pvtool.errors import InputError, check_format
from pvtool.fileio import write_text_atomic
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.params import (
    PLAUSIBLE,
    SUPPLY_MODELS,
    VALVE_NAMES,
    Arm,
    CheckValves,
    ConventionalValve,
    Cylinder,
    Fluid,
    Friction,
    Geometry,
    Rig,
    Sensors,
    Supply,
    Valve,
    ValveDynamics,
)
from pvtool.tomlfile import dataclass_lines, read_toml, toml_value

__all__ = ["FORMAT_VERSION", "load_rig", "read_toml", "rig_from_dict", "rig_to_toml",
           "save_rig", "validate_rig"]

#: Optional tables: name -> (dataclass, used when the table is absent).
_OPTIONAL: dict[str, tuple[type, Any]] = {"check_valves": (CheckValves, CheckValves()),
                                          "friction": (Friction, Friction()),
                                          "sensors": (Sensors, Sensors())}

#: Allowed values of the rig file's text keys.
_CHOICES: dict[str, tuple[str, ...]] = {"supply.model": SUPPLY_MODELS}
#: Keys that may be ``inf`` (no limit).
_MAY_BE_INFINITE = ("supply.P_max", "supply.Q_max")

#: Version of the rig/model file layout this pvtool writes and reads (``rig.format``).
FORMAT_VERSION = 1

_SECTIONS: dict[str, type] = {
    "cylinder": Cylinder,
    "geometry": Geometry,
    "arm": Arm,
    "fluid": Fluid,
    "supply": Supply,
    "valve_dynamics": ValveDynamics,
    "conventional": ConventionalValve,
}


# ----------------------------------------------------------------------------- loading


def _number(src: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{src}: {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{src}: {key} must be finite, got {value!r}")
    return value


def _build(cls: type, table: Any, src: str, prefix: str) -> Any:
    if not isinstance(table, dict):
        raise InputError(f"{src}: [{prefix}] must be a table")
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise InputError(f"{src}: unknown key {prefix}.{unknown[0]}")
    # keys with a default may be left out (files written before they existed)
    missing = [f.name for f in fields(cls) if f.name not in table
               and f.default is MISSING and f.default_factory is MISSING]
    if missing:
        raise InputError(f"{src}: missing key {prefix}.{missing[0]}")
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        key = f"{prefix}.{f.name}"
        if f.name not in table:
            continue
        value = table[f.name]
        if f.type == "str":
            choices = _CHOICES.get(key)
            if not isinstance(value, str) or (choices and value not in choices):
                allowed = " or ".join(repr(c) for c in choices) if choices else "a string"
                raise InputError(f"{src}: {key} must be {allowed}, got {value!r}")
            kwargs[f.name] = value
        elif key in _MAY_BE_INFINITE and value == float("inf"):
            kwargs[f.name] = float("inf")
        elif f.type in ("tuple[float, ...]",):
            if not isinstance(value, list) or not value:
                raise InputError(f"{src}: {key} must be a non-empty list of numbers")
            kwargs[f.name] = tuple(_number(src, f"{key}[{i}]", v) for i, v in enumerate(value))
        else:
            kwargs[f.name] = _number(src, key, value)
    return cls(**kwargs)


def rig_from_dict(doc: dict[str, Any], src: str = "<rig>") -> Rig:
    """Build and validate a :class:`Rig` from a parsed TOML document.

    Raises
    ------
    InputError
        One line naming ``src`` and the offending key.
    """
    expected = {"rig", "valves", *_SECTIONS}
    # [synth]: a truth rig's synthetic-log settings (pvtool.synth.acquisition)
    ignored = {"identification", "provenance", "synth"}
    unknown = sorted(set(doc) - expected - set(_OPTIONAL) - ignored)
    if unknown:
        raise InputError(f"{src}: unknown table [{unknown[0]}]")
    for name in sorted(expected):
        if name not in doc:
            raise InputError(f"{src}: missing table [{name}]")
    head = doc["rig"]
    if not isinstance(head, dict):
        raise InputError(f"{src}: [rig] must be a table")
    unknown = sorted(set(head) - {"name", "dPt", "format"})
    if unknown:
        raise InputError(f"{src}: unknown key rig.{unknown[0]}")
    check_format(src, "rig.format", head.get("format", FORMAT_VERSION), FORMAT_VERSION)
    for key in ("name", "dPt"):
        if key not in head:
            raise InputError(f"{src}: missing key rig.{key}")
    if not isinstance(head["name"], str):
        raise InputError(f"{src}: rig.name must be a string")
    parts = {name: _build(cls, doc[name], src, name) for name, cls in _SECTIONS.items()}
    vdoc = doc["valves"]
    if not isinstance(vdoc, dict):
        raise InputError(f"{src}: [valves] must be a table")
    unknown = sorted(set(vdoc) - set(VALVE_NAMES))
    if unknown:
        raise InputError(f"{src}: unknown valve valves.{unknown[0]} (expected v1..v5)")
    for name in VALVE_NAMES:
        if name not in vdoc:
            raise InputError(f"{src}: missing table [valves.{name}]")
    valves = tuple(_build(Valve, vdoc[n], src, f"valves.{n}") for n in VALVE_NAMES)
    for name, (cls, default) in _OPTIONAL.items():
        parts[name] = _build(cls, doc[name], src, name) if name in doc else default
    rig = Rig(
        name=head["name"],
        dPt=_number(src, "rig.dPt", head["dPt"]),
        valves=valves,
        **parts,
    )
    if "P_max" not in doc["supply"]:  # the relief valve set at the constant supply's Ps
        rig = replace(rig, supply=replace(rig.supply, P_max=rig.supply.Ps))
    validate_rig(rig, src)
    return rig


def load_rig(path: str | Path) -> Rig:
    """Load and validate a rig (or identified model) TOML file.

    Parameters
    ----------
    path : path
        TOML file with the layout written by :func:`save_rig`.
    """
    return rig_from_dict(read_toml(path), str(path))


# -------------------------------------------------------------------------- validation


#: Most knots (opening_grid points) a flow table may have. The tables are unrolled into
#: the compiled engine, whose compile time grows linearly with them (first run of a
#: rig, gcc -O2, 2 shared cores: 10 knots 15 s, 50 knots 42 s, 100 knots 85 s, 200 knots
#: 177 s; BENCHMARKS.md): 50 knots (a point every 0.16 V over 8 V) bounds it below a
#: minute. A table above it is refused (exit 2) before any work.
MAX_KNOTS = 50


def _check(cond: bool, src: str, msg: str) -> None:
    if not cond:
        raise InputError(f"{src}: {msg}")


def _check_table(src: str, key: str, grid: tuple[float, ...], K: tuple[float, ...]) -> None:
    _check(len(grid) <= MAX_KNOTS, src, f"{key}.opening_grid has {len(grid)} knots; at most "
           f"{MAX_KNOTS} are supported (compile time grows with the knots)")
    _check(len(grid) == len(K), src, f"{key}.K has {len(K)} values but opening_grid has "
           f"{len(grid)}")
    _check(len(grid) >= 2, src, f"{key}.opening_grid needs at least 2 points")
    _check(grid[0] == 0.0, src, f"{key}.opening_grid must start at 0 (the deadband edge)")
    _check(all(b > a for a, b in zip(grid, grid[1:], strict=False)), src,
           f"{key}.opening_grid must be strictly increasing")
    _check(K[0] == 0.0, src, f"{key}.K[0] must be 0 (closed at the deadband edge)")
    for i, k in enumerate(K):
        _check(k >= 0.0, src, f"{key}.K[{i}] = {k} is negative")
    for i in range(1, len(K)):
        _check(K[i] >= K[i - 1], src, f"{key}.K is not monotone: K[{i}] = {K[i]} < "
               f"K[{i - 1}] = {K[i - 1]}")
    _check(K[-1] > 0.0, src, f"{key}.K is all zero")


def _plausible_values(rig: Rig, key: str) -> list[tuple[str, float]]:
    """``(key, value)`` of each number of ``rig`` under a :data:`PLAUSIBLE` key."""
    table, name = key.split(".")[0], key.split(".")[-1]
    if table == "rig":
        return [(key, getattr(rig, name))]
    parts = ([(f"valves.{n}", v) for n, v in zip(VALVE_NAMES, rig.valves, strict=True)]
             if table == "valves" else [(table, getattr(rig, table))])
    out = []
    for where, part in parts:
        value = getattr(part, name)
        if isinstance(value, tuple):
            out += [(f"{where}.{name}[{i}]", float(x)) for i, x in enumerate(value)]
        else:
            out.append((f"{where}.{name}", float(value)))
    return out


def _check_plausible(rig: Rig, src: str, tables: tuple[str, ...]) -> None:
    """Refuse a number of the ``tables`` outside its :data:`PLAUSIBLE` range."""
    for key, (low, high, why) in PLAUSIBLE.items():
        if key.split(".")[0] not in tables:
            continue
        for name, value in _plausible_values(rig, key):
            if name in _MAY_BE_INFINITE and value == math.inf:
                continue
            _check(low <= value <= high, src, f"{name} = {value:.6g} is outside the "
                   f"plausible range [{low:g}, {high:g}] ({why}); check its unit")


#: Tables whose ranges are checked first: the volumes and the geometry are evaluated on
#: them.
_GEOMETRY_TABLES = ("cylinder", "geometry")


def validate_rig(rig: Rig, src: str = "<rig>") -> None:
    """Raise ``InputError`` naming the key if a value is unphysical.

    Checks signs and ranges, A2 < A1, positive chamber volumes over the whole stroke, the
    working range of q inside the stroke, monotone non-negative flow tables,
    non-negative check-valve parameters and every number within its plausible range
    (:data:`~pvtool.model.params.PLAUSIBLE`).
    """
    c, g, a = rig.cylinder, rig.geometry, rig.arm
    _check(rig.dPt > 0, src, f"rig.dPt = {rig.dPt} must be > 0")
    _check_plausible(rig, src, _GEOMETRY_TABLES)
    _check(c.A1 > 0, src, f"cylinder.A1 = {c.A1} must be > 0")
    _check(c.A2 > 0, src, f"cylinder.A2 = {c.A2} must be > 0")
    _check(c.A2 < c.A1, src, f"cylinder.A2 = {c.A2} must be < cylinder.A1 = {c.A1}")
    _check(c.stroke > 0, src, f"cylinder.stroke = {c.stroke} must be > 0")
    _check(c.Vh1 > 0, src, f"cylinder.Vh1 = {c.Vh1}: head chamber volume must be > 0 "
           "on the whole stroke")
    _check(c.Vh2 - c.A2 * c.stroke > 0, src, f"cylinder.Vh2 = {c.Vh2}: rod chamber volume "
           f"Vh2 - A2 stroke = {c.Vh2 - c.A2 * c.stroke:.3g} m^3 must be > 0 at full stroke")
    for key in ("a", "b", "Lmin"):
        _check(getattr(g, key) > 0, src, f"geometry.{key} must be > 0")
    _check(g.q_min < g.q_max, src, "geometry.q_min must be < geometry.q_max")
    qs = np.linspace(g.q_min, g.q_max, 201)
    xl = cylinder_position(qs, g)
    _check(float(xl.min()) >= -1e-9, src, f"geometry: x_L = {xl.min():.4g} m < 0 at "
           f"q = {qs[int(xl.argmin())]:.3f} rad (check geometry.Lmin, geometry.q_min)")
    _check(float(xl.max()) <= c.stroke + 1e-9, src, f"geometry: x_L = {xl.max():.4g} m "
           f"beyond cylinder.stroke at q = {qs[int(xl.argmax())]:.3f} rad (check "
           "geometry.q_max)")
    _check(bool(np.all(lever_arm(qs, g) > 0)), src,
           "geometry: dx_L/dq must be > 0 over [q_min, q_max] (check geometry.phi0)")
    _check(a.Jc > 0, src, f"arm.Jc = {a.Jc} must be > 0")
    _check(a.le > 0, src, f"arm.le = {a.le} must be > 0")
    _check(a.Df >= 0, src, f"arm.Df = {a.Df} must be >= 0")
    _check(a.g > 0, src, f"arm.g = {a.g} must be > 0")
    _check(rig.fluid.beta > 0, src, f"fluid.beta = {rig.fluid.beta} must be > 0")
    fl = rig.fluid
    _check(0.0 <= fl.alpha0 <= 0.1, src, f"fluid.alpha0 = {fl.alpha0} must lie in [0, 0.1] "
           "(volume fraction of undissolved air at atmospheric pressure)")
    _check(1.0 <= fl.n_air <= 1.4, src, f"fluid.n_air = {fl.n_air} must lie in [1, 1.4] "
           "(isothermal to adiabatic)")
    _check(rig.supply.Ps > rig.supply.Pt, src, "supply.Ps must be > supply.Pt")
    _check(rig.supply.Pt >= -1e5, src, "supply.Pt must be above -1 bar gauge")
    sp = rig.supply
    _check(sp.margin > 0, src, f"supply.margin = {sp.margin} must be > 0")
    _check(sp.tau_p > 0, src, f"supply.tau_p = {sp.tau_p} must be > 0")
    _check(sp.P_standby > sp.Pt, src, f"supply.P_standby = {sp.P_standby} must be > "
           "supply.Pt")
    _check(sp.P_max > sp.P_standby, src, f"supply.P_max = {sp.P_max} must be > "
           f"supply.P_standby = {sp.P_standby}")
    _check(sp.Q_max > 0, src, f"supply.Q_max = {sp.Q_max} must be > 0 (inf: no limit)")
    _check(sp.V_line > 0, src, f"supply.V_line = {sp.V_line} must be > 0")
    _check(rig.valve_dynamics.wv > 0, src, "valve_dynamics.wv must be > 0")
    _check(rig.valve_dynamics.zv > 0, src, "valve_dynamics.zv must be > 0")
    _check(len(rig.valves) == 5, src, "exactly five valves v1..v5 are needed")
    for name, v in zip(VALVE_NAMES, rig.valves, strict=True):
        key = f"valves.{name}"
        _check_table(src, key, v.opening_grid, v.K)
        _check(v.v_min < v.v_max, src, f"{key}.v_min must be < {key}.v_max")
        _check(v.v_min <= v.deadband < v.v_max, src,
               f"{key}.deadband = {v.deadband} must lie in [v_min, v_max)")
    cv = rig.conventional
    _check_table(src, "conventional", cv.opening_grid, cv.K)
    _check(cv.v_max > 0, src, "conventional.v_max must be > 0")
    _check(0 <= cv.deadband < cv.v_max, src, "conventional.deadband must lie in [0, v_max)")
    _check(0 < cv.port_ratio <= 1, src, f"conventional.port_ratio = {cv.port_ratio} must "
           "lie in (0, 1] (B-port over A-port gain)")
    ck = rig.check_valves
    _check(ck.P_crack >= 0, src, f"check_valves.P_crack = {ck.P_crack} must be >= 0")
    _check(ck.G >= 0, src, f"check_valves.G = {ck.G} must be >= 0 (0: no check valves)")
    fr = rig.friction
    _check(fr.Tc >= 0, src, f"friction.Tc = {fr.Tc} must be >= 0 (0: none)")
    _check(fr.qd_eps > 0, src, f"friction.qd_eps = {fr.qd_eps} must be > 0")
    tol = rig.sensors.vacuum_tolerance
    _check(0 <= tol <= 1e6, src, f"sensors.vacuum_tolerance = {tol} must lie in [0, 1e6] Pa "
           "(0 to 10 bar)")
    _check_plausible(rig, src, tuple({k.split(".")[0] for k in PLAUSIBLE}
                                     - set(_GEOMETRY_TABLES)))


# ------------------------------------------------------------------------------ saving


def rig_to_toml(rig: Rig, extra: str = "") -> str:
    """Render ``rig`` as TOML text with unit comments; ``extra`` is appended verbatim."""
    out = [
        "# pvtool rig parameters, SI units",
        "[rig]",
        f"format = {FORMAT_VERSION}  # file layout version",
        f"name = {toml_value(rig.name)}",
        f"dPt = {float(rig.dPt)!r}  # Pa, laminar transition of the orifice law",
        "",
    ]
    for name in ("cylinder", "geometry", "arm", "fluid", "supply", "valve_dynamics"):
        out += [f"[{name}]", *dataclass_lines(getattr(rig, name)), ""]
    for name, v in zip(VALVE_NAMES, rig.valves, strict=True):
        out += [f"[valves.{name}]", *dataclass_lines(v), ""]
    out += ["[conventional]", *dataclass_lines(rig.conventional), ""]
    out += ["[check_valves]", *dataclass_lines(rig.check_valves), ""]
    out += ["[friction]", *dataclass_lines(rig.friction), ""]
    out += ["[sensors]", *dataclass_lines(rig.sensors), ""]
    text = "\n".join(out)
    if extra:
        text += "\n" + extra.rstrip("\n") + "\n"
    return text


def save_rig(rig: Rig, path: str | Path, *, extra: str = "", force: bool = True) -> None:
    """Write ``rig`` to ``path`` (atomically); ``load_rig`` reads it back exactly."""
    write_text_atomic(path, rig_to_toml(rig, extra), force=force)


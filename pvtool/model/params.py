"""Rig parameters: frozen dataclasses, loaded from and saved to TOML.

Every quantity is SI (m, m^2, m^3, kg, N m, Pa, s, rad, V for valve commands). The TOML
layout mirrors the dataclasses: one table per part (``[cylinder]``, ``[geometry]``,
``[arm]``, ``[fluid]``, ``[supply]``, ``[valve_dynamics]``, ``[valves.v1]`` ..
``[valves.v5]``, ``[conventional]``) plus ``[rig]`` with the name and the orifice
regularisation ``dPt``. Each field's unit is in its ``metadata``; ``save_rig`` writes
it as a comment.

A flow table ``K`` is given over ``opening_grid``, the opening *above the deadband* in
volts (first point 0, where ``K`` is 0); see :func:`pvtool.model.valves.flow_gain`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from pvtool.errors import InputError
from pvtool.fileio import write_text_atomic

VALVE_NAMES = ("v1", "v2", "v3", "v4", "v5")
#: Version of the rig/model file layout this pvtool writes and reads (``rig.format``).
FORMAT_VERSION = 1


def _f(unit: str, doc: str = "") -> Any:
    return field(metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class Cylinder:
    """Single-rod cylinder: head area A1 and rod-side annulus A2 (m^2), stroke (m),
    dead volumes Vh1, Vh2 (m^3) at x_L = 0 including hoses."""

    A1: float = _f("m^2", "head-side piston area")
    A2: float = _f("m^2", "rod-side annulus area")
    stroke: float = _f("m", "cylinder stroke")
    Vh1: float = _f("m^3", "head chamber volume at x_L = 0, hoses included")
    Vh2: float = _f("m^3", "rod chamber volume at x_L = 0, hoses included")


@dataclass(frozen=True)
class Geometry:
    """Cylinder mounting: L(q) = sqrt(a^2 + b^2 - 2ab cos(q + phi0)), x_L = L - Lmin."""

    a: float = _f("m", "joint to cylinder base")
    b: float = _f("m", "joint to rod eye")
    Lmin: float = _f("m", "cylinder pin-to-pin length at x_L = 0")
    phi0: float = _f("rad", "angle offset between the two mounting arms at q = 0")
    q_min: float = _f("rad", "lowest boom angle of the working range")
    q_max: float = _f("rad", "highest boom angle of the working range")


@dataclass(frozen=True)
class Arm:
    """Boom dynamics: M = Jc + mL le^2, Gc(q) = Gc0 cos(q), lg(q) = le cos(q + psi)."""

    Jc: float = _f("kg m^2", "boom inertia without payload")
    Gc0: float = _f("N m", "boom gravity torque amplitude, Gc(q) = Gc0 cos q")
    le: float = _f("m", "payload lever arm")
    psi: float = _f("rad", "payload lever angle offset")
    Df: float = _f("N m s/rad", "viscous damping")
    g: float = _f("m/s^2", "gravity")


@dataclass(frozen=True)
class Fluid:
    """Hydraulic fluid."""

    beta: float = _f("Pa", "effective bulk modulus")


@dataclass(frozen=True)
class Supply:
    """Constant-pressure supply and tank (gauge pressures)."""

    Ps: float = _f("Pa", "supply pressure")
    Pt: float = _f("Pa", "tank pressure")


@dataclass(frozen=True)
class ValveDynamics:
    """Second-order valve opening dynamics wv^2 / (s^2 + 2 zv wv s + wv^2)."""

    wv: float = _f("rad/s", "natural frequency")
    zv: float = _f("-", "damping ratio")


@dataclass(frozen=True)
class Valve:
    """One cartridge valve: flow table K over the opening above the deadband."""

    opening_grid: tuple[float, ...] = _f("V", "opening above the deadband, from 0")
    K: tuple[float, ...] = _f("m^3/s/sqrt(Pa)", "flow gain at each grid point, K[0] = 0")
    deadband: float = _f("V", "command below which the valve is closed")
    v_min: float = _f("V", "lowest command")
    v_max: float = _f("V", "highest command (full opening)")


@dataclass(frozen=True)
class ConventionalValve:
    """Four-way proportional valve with linked meter-in/meter-out orifices.

    One spool command u in [-v_max, v_max]: u > 0 opens P->A and B->T (extend), u < 0
    opens A->T and P->B. Every orifice has the same table K over |u| - deadband.
    """

    opening_grid: tuple[float, ...] = _f("V", "spool opening above the deadband, from 0")
    K: tuple[float, ...] = _f("m^3/s/sqrt(Pa)", "flow gain of each orifice, K[0] = 0")
    deadband: float = _f("V", "spool overlap")
    v_max: float = _f("V", "largest spool command magnitude")


@dataclass(frozen=True)
class Rig:
    """The whole rig: mechanics, hydraulics, the five valves and the baseline valve."""

    name: str
    dPt: float = field(metadata={"unit": "Pa", "doc": "laminar transition of reg_sqrt"})
    cylinder: Cylinder = None  # type: ignore[assignment]
    geometry: Geometry = None  # type: ignore[assignment]
    arm: Arm = None  # type: ignore[assignment]
    fluid: Fluid = None  # type: ignore[assignment]
    supply: Supply = None  # type: ignore[assignment]
    valve_dynamics: ValveDynamics = None  # type: ignore[assignment]
    valves: tuple[Valve, ...] = ()
    conventional: ConventionalValve = None  # type: ignore[assignment]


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
    missing = [n for n in names if n not in table]
    if missing:
        raise InputError(f"{src}: missing key {prefix}.{missing[0]}")
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        key = f"{prefix}.{f.name}"
        value = table[f.name]
        if f.type in ("tuple[float, ...]",):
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
    unknown = sorted(set(doc) - expected - {"identification", "provenance"})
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
    fmt = head.get("format", FORMAT_VERSION)
    if isinstance(fmt, bool) or not isinstance(fmt, int) or fmt < 1:
        raise InputError(f"{src}: rig.format must be a positive integer, got {fmt!r}")
    if fmt > FORMAT_VERSION:
        raise InputError(f"{src}: rig.format = {fmt} was written by a newer pvtool; this one "
                         f"reads format {FORMAT_VERSION} (upgrade pvtool)")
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
    rig = Rig(
        name=head["name"],
        dPt=_number(src, "rig.dPt", head["dPt"]),
        valves=valves,
        **parts,
    )
    validate_rig(rig, src)
    return rig


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing or malformed file is a one-line ``InputError``."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a TOML file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: invalid TOML: {err}") from None


def load_rig(path: str | Path) -> Rig:
    """Load and validate a rig (or identified model) TOML file.

    Parameters
    ----------
    path : path
        TOML file with the layout written by :func:`save_rig`.
    """
    return rig_from_dict(read_toml(path), str(path))


# -------------------------------------------------------------------------- validation


def _check(cond: bool, src: str, msg: str) -> None:
    if not cond:
        raise InputError(f"{src}: {msg}")


def _check_table(src: str, key: str, grid: tuple[float, ...], K: tuple[float, ...]) -> None:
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


def validate_rig(rig: Rig, src: str = "<rig>") -> None:
    """Raise ``InputError`` naming the key if a value is unphysical.

    Checks signs and ranges, A2 < A1, positive chamber volumes over the whole stroke, the
    working range of q inside the stroke, and monotone non-negative flow tables.
    """
    c, g, a = rig.cylinder, rig.geometry, rig.arm
    _check(rig.dPt > 0, src, f"rig.dPt = {rig.dPt} must be > 0")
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
    from pvtool.model.kinematics import cylinder_position, lever_arm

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
    _check(rig.supply.Ps > rig.supply.Pt, src, "supply.Ps must be > supply.Pt")
    _check(rig.supply.Pt >= -1e5, src, "supply.Pt must be above -1 bar gauge")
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


# ------------------------------------------------------------------------------ saving


def _toml_string(text: str) -> str:
    """A TOML basic string: backslash, quote and control characters escaped."""
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return repr(float(value))


def _section_lines(obj: Any) -> list[str]:
    lines = []
    for f in fields(obj):
        unit = f.metadata.get("unit", "")
        doc = f.metadata.get("doc", "")
        comment = f"  # {unit}" + (f", {doc}" if doc else "") if unit else ""
        lines.append(f"{f.name} = {_fmt(getattr(obj, f.name))}{comment}")
    return lines


def rig_to_toml(rig: Rig, extra: str = "") -> str:
    """Render ``rig`` as TOML text with unit comments; ``extra`` is appended verbatim."""
    out = [
        "# pvtool rig parameters, SI units",
        "[rig]",
        f"format = {FORMAT_VERSION}  # file layout version",
        f"name = {_fmt(rig.name)}",
        f"dPt = {_fmt(rig.dPt)}  # Pa, laminar transition of the orifice law",
        "",
    ]
    for name in ("cylinder", "geometry", "arm", "fluid", "supply", "valve_dynamics"):
        out += [f"[{name}]", *_section_lines(getattr(rig, name)), ""]
    for name, v in zip(VALVE_NAMES, rig.valves, strict=True):
        out += [f"[valves.{name}]", *_section_lines(v), ""]
    out += ["[conventional]", *_section_lines(rig.conventional), ""]
    text = "\n".join(out)
    if extra:
        text += "\n" + extra.rstrip("\n") + "\n"
    return text


def save_rig(rig: Rig, path: str | Path, *, extra: str = "", force: bool = True) -> None:
    """Write ``rig`` to ``path`` (atomically); ``load_rig`` reads it back exactly."""
    write_text_atomic(path, rig_to_toml(rig, extra), force=force)


"""Jerk-limited point-to-point trajectories of the boom joint angle ``q`` (docs/control.md,
"Trajectories and scenarios").

A run is *hold - raise - hold - lower - hold*:

* hold at ``q0`` from 0 s until ``t_up``;
* move by ``+dq`` with a 7-segment jerk-limited profile (jerk ``+j, 0, -j, 0, -j, 0, +j``:
  jerk-up, constant acceleration, jerk-down, cruise at constant velocity, and the mirror
  image to stop);
* hold at ``q0 + dq`` until ``t_down``;
* the same move by ``-dq`` back to ``q0``;
* hold at ``q0`` until ``t_end``.

When the move is too short to reach ``vmax`` (or ``amax``), the cruise (or the
constant-acceleration) segments collapse to zero length and the actual peak velocity and
acceleration are computed from the distance (see :func:`move_profile`, in
:mod:`pvtool.control.move_profile`). The jerk is piecewise constant with magnitude
``jmax``; acceleration, velocity and position are its exact analytic integrals, so
``q_d``, ``qd_d`` and ``qdd_d`` are continuous and ``qddd_d`` is known everywhere (the
ARC needs it through ``dP_Ld/dt``).

All quantities are SI: rad, rad/s, rad/s^2, rad/s^3 and s.

User presets (TOML)
-------------------
A user preset is a TOML file with a single ``[trajectory]`` table holding every field of
:class:`TrajectorySpec`; no key may be missing and no other key is allowed::

    [trajectory]
    name = "slow"
    q0 = -0.2        # start angle, rad
    dq = 0.3         # move amplitude, rad (positive = up)
    vmax = 0.08      # velocity limit, rad/s
    amax = 0.2       # acceleration limit, rad/s^2
    jmax = 2.0       # jerk limit, rad/s^3
    t_up = 0.5       # start of the raise, s
    t_down = 5.0     # start of the lowering, s
    t_end = 12.0     # end of the run, s

Numbers may be written as integers or floats. :func:`load_trajectory_toml` reads such a
file, :func:`save_trajectory_toml` writes one, and :func:`get_trajectory` accepts either
a preset name (``"slow"``, ``"fast"``) or a path to such a file.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from pvtool.control.move_profile import MoveProfile, move_profile
from pvtool.errors import InputError
from pvtool.fileio import write_text_atomic
from pvtool.model.kinematics import cylinder_position
from pvtool.model.params import Rig
from pvtool.tomlfile import read_toml, table_lines

__all__ = [
    "PRESETS",
    "MoveProfile",
    "TrajectorySample",
    "TrajectorySpec",
    "check_angles",
    "evaluate",
    "get_trajectory",
    "load_trajectory_toml",
    "move_duration",
    "move_profile",
    "moving_intervals",
    "save_trajectory_toml",
    "switch_times",
]

#: Units of the numeric fields of :class:`TrajectorySpec`, used in messages and files.
FIELD_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "q0": "rad",
        "dq": "rad",
        "vmax": "rad/s",
        "amax": "rad/s^2",
        "jmax": "rad/s^3",
        "t_up": "s",
        "t_down": "s",
        "t_end": "s",
    }
)

_TABLE = "trajectory"
#: Longest run, s: the engine keeps every 1 ms control period (about 0.7 MB of frame per
#: simulated second, as much again while it runs), so 600 s (ten minutes, far beyond a
#: move and its holds: the presets last 6 and 12 s) stays near 1 GB, and a typo such as
#: t_end = 1e6 (many GB) is refused before anything is allocated.
T_END_MAX = 600.0


# --------------------------------------------------------------------------------------
# Whole run
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrajectorySpec:
    """An up-hold-down-hold run of the boom angle, all SI.

    Parameters
    ----------
    name : str
        Name of the trajectory (preset name or user label).
    q0 : float
        Start (and end) angle, rad.
    dq : float
        Move amplitude, rad; positive = up. Must be non-zero.
    vmax, amax, jmax : float
        Velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) limits, ``> 0``.
    t_up : float
        Start of the raise, s (``>= 0``).
    t_down : float
        Start of the lowering, s; the raise must have finished by then.
    t_end : float
        End of the run, s; the lowering must have finished by then; at most
        :data:`T_END_MAX`.

    Raises
    ------
    InputError
        A field has the wrong type, is not finite, violates a limit, or the moves do not
        fit in the time plan. The one-line message names the field.
    """

    name: str
    q0: float
    dq: float
    vmax: float
    amax: float
    jmax: float
    t_up: float
    t_down: float
    t_end: float

    def __post_init__(self) -> None:
        label = f"trajectory {self.name!r}" if isinstance(self.name, str) else "trajectory"
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"{label}: name must be a non-empty string, got {self.name!r}")
        for key, unit in FIELD_UNITS.items():
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise InputError(
                    f"{label}: {key} must be a number ({unit}), got {type(value).__name__}"
                )
            value = float(value)
            if not math.isfinite(value):
                raise InputError(f"{label}: {key} must be finite ({unit}), got {value}")
            object.__setattr__(self, key, value)
        for key in ("vmax", "amax", "jmax"):
            if getattr(self, key) <= 0:
                raise InputError(
                    f"{label}: {key} must be positive ({FIELD_UNITS[key]}), "
                    f"got {getattr(self, key)}"
                )
        if self.dq == 0:
            raise InputError(f"{label}: dq must be non-zero (rad)")
        if self.t_up < 0:
            raise InputError(f"{label}: t_up must be >= 0 s, got {self.t_up}")
        duration = move_duration(self)
        raise_end = self.t_up + duration
        if raise_end > self.t_down:
            raise InputError(
                f"{label}: t_down = {self.t_down} s is before the raise ends at "
                f"{raise_end:.6g} s (t_up {self.t_up} s + move {duration:.6g} s)"
            )
        if self.t_end > T_END_MAX:
            raise InputError(f"{label}: t_end = {self.t_end:g} s is longer than the "
                             f"{T_END_MAX:g} s a run may last (its 1 ms log is kept in "
                             "memory); give a shorter t_end")
        lower_end = self.t_down + duration
        if lower_end > self.t_end:
            raise InputError(
                f"{label}: t_end = {self.t_end} s is before the lowering ends at "
                f"{lower_end:.6g} s (t_down {self.t_down} s + move {duration:.6g} s)"
            )

    @property
    def profile(self) -> MoveProfile:
        """Segment durations and peaks of the raise (the lowering is its mirror)."""
        return move_profile(abs(self.dq), self.vmax, self.amax, self.jmax)


def check_angles(spec: TrajectorySpec, rig: Rig, src: str = "") -> None:
    """Refuse a trajectory whose angles, q0 and q0 + dq, leave the rig's working range
    ``[geometry.q_min, geometry.q_max]`` (over which the rig file's check keeps the
    piston inside its stroke): beyond it the piston would run past its end stop.
    ``src`` names the trajectory's file (default: its name)."""
    g = rig.geometry
    where = src or f"trajectory {spec.name!r}"
    for key, q in (("q0", spec.q0), ("q0 + dq", spec.q0 + spec.dq)):
        if not g.q_min <= q <= g.q_max:
            x = float(cylinder_position(q, g))
            raise InputError(f"{where}: {key} = {q:.6g} rad is outside the rig's working "
                             f"range [{g.q_min:g}, {g.q_max:g}] rad (geometry.q_min, "
                             f"q_max; the piston would be at x_L = {x:.3g} m, outside "
                             f"its stroke [0, {rig.cylinder.stroke:g}] m); give angles "
                             "inside it")


def move_duration(spec: TrajectorySpec) -> float:
    """Duration of the raise (and of the lowering), s."""
    return move_profile(abs(spec.dq), spec.vmax, spec.amax, spec.jmax).duration


def moving_intervals(spec: TrajectorySpec) -> list[tuple[float, float]]:
    """``[(start, end)]`` times of the raise and of the lowering, s."""
    duration = move_duration(spec)
    return [(spec.t_up, spec.t_up + duration), (spec.t_down, spec.t_down + duration)]


# Jerk signs of the 7 segments of a positive move.
_JERK_PATTERN = np.array([1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0])


@lru_cache(maxsize=64)
def _segment_table(spec: TrajectorySpec) -> tuple[np.ndarray, ...]:
    """Start times, jerks and (q, qd, qdd) at the start of every segment of the run.

    Segments: hold, 7 segments of the raise, hold, 7 segments of the lowering, hold. The
    states are integrated over the segment *durations* (not differences of start times,
    which would lose digits); the holds are set to their exact angles.
    """
    prof = spec.profile
    durations = prof.durations
    sign = math.copysign(1.0, spec.dq)
    offsets = np.concatenate(([0.0], np.cumsum(durations)))
    starts: list[float] = [0.0]
    jerks: list[float] = [0.0]
    states: list[tuple[float, float, float]] = [(spec.q0, 0.0, 0.0)]
    moves = (
        (spec.t_up, sign, spec.q0, spec.q0 + spec.dq),
        (spec.t_down, -sign, spec.q0 + spec.dq, spec.q0),
    )
    for t0, s, q_from, q_to in moves:
        q, v, a = q_from, 0.0, 0.0
        for h, pattern in zip(durations, _JERK_PATTERN, strict=True):
            jj = s * prof.jmax * float(pattern) + 0.0  # + 0.0: no -0.0 in the holds
            states.append((q, v, a))
            jerks.append(jj)
            q, v, a = (
                q + h * (v + h * (a / 2.0 + h * jj / 6.0)),
                v + h * (a + h * jj / 2.0),
                a + jj * h,
            )
        starts.extend((t0 + offsets[:-1]).tolist())
        starts.append(t0 + offsets[-1])
        jerks.append(0.0)
        states.append((q_to, 0.0, 0.0))  # snap the hold to its exact angle
    t = np.array(starts)
    jk = np.array(jerks)
    q_arr, v_arr, a_arr = (np.array(col) for col in zip(*states, strict=True))
    for arr in (t, jk, q_arr, v_arr, a_arr):
        arr.setflags(write=False)
    return t, jk, q_arr, v_arr, a_arr


def switch_times(spec: TrajectorySpec) -> np.ndarray:
    """Times at which the jerk may switch (segment starts, incl. collapsed ones), s."""
    return _segment_table(spec)[0][1:].copy()


@dataclass(frozen=True)
class TrajectorySample:
    """Desired trajectory sampled at times ``t``.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times, s (as given, not clamped).
    q_d, qd_d, qdd_d, qddd_d : numpy.ndarray
        Desired angle (rad), velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3),
        same shape as ``t``.
    """

    t: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    qddd_d: np.ndarray


def evaluate(spec: TrajectorySpec, t: Any) -> TrajectorySample:
    """Evaluate the desired angle and its first three derivatives (vectorised).

    Parameters
    ----------
    spec : TrajectorySpec
        The run.
    t : array_like
        Times, s. Times before 0 or after ``t_end`` give the first or last hold.

    Returns
    -------
    TrajectorySample
        ``q_d`` (rad), ``qd_d`` (rad/s), ``qdd_d`` (rad/s^2), ``qddd_d`` (rad/s^3) with the
        shape of ``t``. The jerk is right-continuous at the switch times.
    """
    t_arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t_arr)):
        raise ValueError("evaluate: times must be finite")
    starts, jerks, q0, v0, a0 = _segment_table(spec)
    tc = np.clip(t_arr.ravel(), 0.0, spec.t_end)
    k = np.clip(np.searchsorted(starts, tc, side="right") - 1, 0, starts.size - 1)
    tau = tc - starts[k]
    jj, aa, vv, qq = jerks[k], a0[k], v0[k], q0[k]
    qdd = aa + jj * tau
    qd = vv + tau * (aa + tau * jj / 2.0)
    q = qq + tau * (vv + tau * (aa / 2.0 + tau * jj / 6.0))
    shape = t_arr.shape
    return TrajectorySample(
        t=t_arr,
        q_d=q.reshape(shape),
        qd_d=qd.reshape(shape),
        qdd_d=qdd.reshape(shape),
        qddd_d=jj.reshape(shape),
    )


# --------------------------------------------------------------------------------------
# Presets and TOML
# --------------------------------------------------------------------------------------

PRESETS: Mapping[str, TrajectorySpec] = MappingProxyType(
    {
        "slow": TrajectorySpec(
            name="slow", q0=-0.2, dq=0.3, vmax=0.08, amax=0.2, jmax=2.0,
            t_up=0.5, t_down=5.0, t_end=12.0,
        ),
        "fast": TrajectorySpec(
            name="fast", q0=-0.3, dq=0.6, vmax=1.0, amax=5.0, jmax=100.0,
            t_up=0.5, t_down=3.0, t_end=6.0,
        ),
    }
)  # fmt: skip


def load_trajectory_toml(path: str | os.PathLike) -> TrajectorySpec:
    """Read a user preset from a TOML file (format in the module docstring).

    Parameters
    ----------
    path : path
        TOML file with a ``[trajectory]`` table.

    Returns
    -------
    TrajectorySpec

    Raises
    ------
    InputError
        The file cannot be read or is not valid TOML; a key is missing, unknown or has the
        wrong type; or the spec is invalid. The message names the file and the key.
    """
    path = Path(path)
    doc = read_toml(path)
    extra = sorted(set(doc) - {_TABLE})
    if extra:
        raise InputError(f"{path}: unknown key {extra[0]!r}; only a [{_TABLE}] table is allowed")
    table = doc.get(_TABLE)
    if table is None:
        raise InputError(f"{path}: missing table [{_TABLE}]")
    if not isinstance(table, dict):
        raise InputError(f"{path}: key {_TABLE!r} must be a table [{_TABLE}]")
    names = [f.name for f in fields(TrajectorySpec)]
    unknown = [k for k in table if k not in names]
    if unknown:
        raise InputError(
            f"{path}: [{_TABLE}] unknown key {unknown[0]!r}; allowed: {', '.join(names)}"
        )
    for key in names:
        if key not in table:
            unit = f" ({FIELD_UNITS[key]})" if key in FIELD_UNITS else ""
            raise InputError(f"{path}: [{_TABLE}] missing key {key!r}{unit}")
        value = table[key]
        if key == "name":
            if not isinstance(value, str):
                raise InputError(
                    f"{path}: [{_TABLE}] key 'name' must be a string, got {type(value).__name__}"
                )
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(
                f"{path}: [{_TABLE}] key {key!r} must be a number ({FIELD_UNITS[key]}), "
                f"got {type(value).__name__}"
            )
    try:
        return TrajectorySpec(**table)
    except InputError as err:
        raise InputError(f"{path}: {err}") from err


def save_trajectory_toml(
    spec: TrajectorySpec, path: str | os.PathLike, *, force: bool = True
) -> None:
    """Write ``spec`` as a TOML user preset that :func:`load_trajectory_toml` reads back.

    Parameters
    ----------
    spec : TrajectorySpec
        The run to save.
    path : path
        Output file; written atomically (temporary file, then rename).
    force : bool
        When False and ``path`` exists, raise ``InputError`` instead of replacing it.
    """
    table: dict[str, Any] = {f.name: getattr(spec, f.name) for f in fields(TrajectorySpec)}
    units = ", ".join(f"{k} [{u}]" for k, u in FIELD_UNITS.items())
    header = f"# pvtool trajectory preset (SI units): {units}\n"
    write_text_atomic(path, header + "\n".join(table_lines(_TABLE, table)), force=force)


def get_trajectory(name_or_path: str | os.PathLike) -> TrajectorySpec:
    """Return a preset by name (``"slow"``, ``"fast"``) or load a TOML user preset.

    A preset name wins over a file of the same name in the working directory.

    Raises
    ------
    InputError
        Neither a preset name nor a readable, valid TOML preset.
    """
    key = os.fspath(name_or_path)
    if key in PRESETS:
        return PRESETS[key]
    path = Path(key)
    if path.suffix.lower() == ".toml" or path.exists():
        return load_trajectory_toml(path)
    raise InputError(
        f"unknown trajectory {key!r}: give a preset name ({', '.join(PRESETS)}) "
        "or a path to a .toml file"
    )

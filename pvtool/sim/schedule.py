"""Schedules of the plant's exogenous inputs: the payload and the disturbance torque.

A :class:`Schedule` is a list of points ``(t_i, v_i)`` with ``t_0 = 0`` s and strictly
increasing times, of one of two kinds:

* ``step`` (the payload, kg): piecewise constant, ``v_i`` from ``t_i`` until the next
  point;
* ``linear`` (the disturbance torque, N m): linear between the points, the last value
  held after the last point (a load that builds up and stays).

The plant samples a schedule at the start ``t_k`` of each control period and holds the
value over the period (like the controller's commands): a payload step at 4.8 s acts from
the first period that starts at or after 4.8 s. Text form (the CLI's ``--payload`` and
``--disturbance``): one number, a constant (``25``), or ``value@time`` points separated
by commas, times in s (``0@0,25@4.8``). :func:`parse_schedule` reads it.

:class:`PlantSchedule` joins a payload and a disturbance schedule and gives the engine its
plant input rows per period (:meth:`PlantSchedule.inputs`). The physics of a payload
change: the payload is a point mass at the lever arm ``le``, picked up at zero velocity
(from a support), so the angular momentum about the joint is kept,
``M(m_before) qd- = M(m_after) qd+`` with ``M(m) = Jc + m le^2``: the boom's velocity
drops by the inertia ratio at that instant (no change at rest, where the payload scenario's
schedule picks up); inertia and gravity load change at that instant. A payload set down leaves
with the boom's velocity: ``qd`` is continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pvtool.errors import InputError
from pvtool.model.params import Arm

Kind = Literal["step", "linear"]

#: Times within this many seconds of a period start count as that period (rounding).
_T_TOL = 1e-9


def _num(x: float) -> str:
    """A number in a schedule's text and labels: up to 12 significant digits."""
    return f"{x:.12g}"


@dataclass(frozen=True)
class Schedule:
    """Points ``(times[i], values[i])`` of a plant input (see the module docstring):
    ``times[0] = 0`` s, strictly increasing; ``kind`` ``step`` (piecewise constant) or
    ``linear`` (linear between points, last value held)."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    kind: Kind = "step"

    @classmethod
    def constant(cls, value: float, kind: Kind = "step") -> Schedule:
        """The schedule that is ``value`` throughout."""
        return cls((0.0,), (float(value),), kind)

    @property
    def is_constant(self) -> bool:
        """Whether the value never changes."""
        return len(set(self.values)) == 1

    @property
    def initial(self) -> float:
        """The value at t = 0."""
        return self.values[0]

    def at(self, t: np.ndarray) -> np.ndarray:
        """Values at the times ``t`` (s), as the plant samples them."""
        t = np.asarray(t, dtype=float)
        if self.kind == "linear":
            return np.interp(t, self.times, self.values)
        idx = np.searchsorted(np.asarray(self.times), t + _T_TOL, side="right") - 1
        return np.asarray(self.values)[np.clip(idx, 0, None)]

    @property
    def text(self) -> str:
        """The text form :func:`parse_schedule` reads back: ``25`` or ``0@0,25@4.8``."""
        if len(self.times) == 1:
            return _num(self.values[0])
        return ",".join(f"{_num(v)}@{_num(t)}" for t, v in zip(self.times, self.values,
                                                                strict=True))

    def label(self, unit: str) -> str:
        """File-name form: ``25kg``, or ``0kg@0s+25kg@4.8s`` for a schedule."""
        if len(self.times) == 1:
            return f"{_num(self.values[0])}{unit}"
        return "+".join(f"{_num(v)}{unit}@{_num(t)}s" for t, v in zip(self.times, self.values,
                                                                       strict=True))

    def describe(self, unit: str) -> str:
        """Human form: ``25 kg`` or ``0 kg from 0 s, 25 kg from 4.8 s``; a linear schedule
        ``0 N m at 0 s, 900 N m at 3 s, ...`` (linear in between)."""
        if len(self.times) == 1:
            return f"{_num(self.values[0])} {unit}"
        word = "from" if self.kind == "step" else "at"
        return ", ".join(f"{_num(v)} {unit} {word} {_num(t)} s"
                         for t, v in zip(self.times, self.values, strict=True))


def parse_schedule(text: str, option: str, kind: Kind, *, unit: str,
                   nonnegative: bool = False) -> Schedule:
    """A :class:`Schedule` from its text form (see the module docstring).

    Parameters
    ----------
    text : ``25`` or ``0@0,25@4.8`` (values in ``unit``, times in s)
    option : the option it came from, named in error messages (``--payload``)
    kind : ``step`` or ``linear``
    nonnegative : refuse negative values (a payload)

    Raises
    ------
    InputError
        One line naming ``option``: bad syntax, a non-finite or negative value, a first
        time other than 0 s, times not increasing.
    """
    where = f"{option} {text}"
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) == 1 and "@" not in parts[0]:
        return Schedule.constant(_value(parts[0], where, unit, nonnegative), kind)
    times, values = [], []
    for p in parts:
        v, sep, t = p.partition("@")
        if not sep:
            raise InputError(f"{where}: expected value@time points separated by commas "
                             f"(e.g. 0@0,25@4.8), got {p!r}")
        values.append(_value(v, where, unit, nonnegative))
        times.append(_number(t, where, "time"))
    if times[0] != 0.0:
        raise InputError(f"{where}: the first point must be at 0 s (e.g. "
                         f"{_num(values[0])}@0,...), got {_num(times[0])} s")
    for a, b in zip(times, times[1:], strict=False):
        if not b > a:
            raise InputError(f"{where}: times must increase, {_num(b)} s follows "
                             f"{_num(a)} s")
    return Schedule(tuple(times), tuple(values), kind)


def _number(text: str, where: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InputError(f"{where}: {what} {text.strip()!r} is not a number") from None
    if not math.isfinite(x):
        raise InputError(f"{where}: {what} {text.strip()!r} is not finite")
    return x


def _value(text: str, where: str, unit: str, nonnegative: bool) -> float:
    x = _number(text, where, "value")
    if nonnegative and x < 0:
        raise InputError(f"{where}: {_num(x)} {unit} is negative (must be >= 0)")
    return x


def _no_payload() -> Schedule:
    return Schedule.constant(0.0, "step")


def _no_torque() -> Schedule:
    return Schedule.constant(0.0, "linear")


@dataclass(frozen=True)
class PlantSchedule:
    """The plant's exogenous inputs over a run: the payload (kg, ``step``) and the
    disturbance torque (N m, ``linear``, positive raising the boom, the T of Eq. (2))."""

    payload: Schedule = _no_payload()
    disturbance: Schedule = _no_torque()

    @classmethod
    def constant(cls, mL: float = 0.0, T: float = 0.0) -> PlantSchedule:
        """Constant payload ``mL`` (kg) and torque ``T`` (N m)."""
        return cls(Schedule.constant(mL, "step"), Schedule.constant(T, "linear"))

    def inputs(self, t: np.ndarray, arm: Arm) -> np.ndarray:
        """Plant input rows for the periods starting at ``t`` (s), shape ``(3, len(t))``:
        payload mL (kg), torque T (N m) and the factor on qd at the period start (the
        angular momentum kept when a payload is picked up, see the module docstring)."""
        m = self.payload.at(t)
        M = arm.Jc + m * arm.le**2
        scale = np.ones_like(m)
        if len(m) > 1:
            scale[1:] = np.where(m[1:] > m[:-1], M[:-1] / M[1:], 1.0)
        return np.vstack([m, self.disturbance.at(t), scale])

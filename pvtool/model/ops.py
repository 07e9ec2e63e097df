"""Math that works on floats, numpy arrays and CasADi symbols alike.

Physics functions call these instead of ``numpy`` or ``casadi`` directly, so a single
definition serves simulation (numbers), the compiled engine and the controller (SX) and
identification (SX/MX with automatic differentiation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*args: Any) -> bool:
    """True if any argument is a CasADi SX, MX or DM."""
    return any(isinstance(a, _CASADI_TYPES) for a in args)


def sqrt(x: Any) -> Any:
    """Square root."""
    return ca.sqrt(x) if is_symbolic(x) else np.sqrt(x)


def exp(x: Any) -> Any:
    """Exponential."""
    return ca.exp(x) if is_symbolic(x) else np.exp(x)


def cos(x: Any) -> Any:
    """Cosine."""
    return ca.cos(x) if is_symbolic(x) else np.cos(x)


def sin(x: Any) -> Any:
    """Sine."""
    return ca.sin(x) if is_symbolic(x) else np.sin(x)


@dataclass(frozen=True)
class Offset:
    """An angle offset ``a`` (rad) with its cosine ``c`` and sine ``s``, computed once
    (:func:`offset`): :func:`cos_sum` and :func:`sin_sum` of several offsets of one angle
    then share that angle's cosine and sine (one ``sincos`` in the compiled code)."""

    a: Any
    c: Any
    s: Any


def offset(a: Any) -> Offset:
    """The angle offset ``a`` (rad) with its cosine and sine."""
    return Offset(a, cos(a), sin(a))


def cos_sum(q: Any, a: Any) -> Any:
    """cos(q + a) for an angle ``q`` and an offset ``a`` (rad, or an :class:`Offset`:
    cos q cos a - sin q sin a)."""
    if isinstance(a, Offset):
        return cos(q) * a.c - sin(q) * a.s
    return cos(q + a)


def sin_sum(q: Any, a: Any) -> Any:
    """sin(q + a) for an angle ``q`` and an offset ``a`` (rad, or an :class:`Offset`:
    sin q cos a + cos q sin a)."""
    if isinstance(a, Offset):
        return sin(q) * a.c + cos(q) * a.s
    return sin(q + a)


def fmax(a: Any, b: Any) -> Any:
    """Elementwise maximum."""
    return ca.fmax(a, b) if is_symbolic(a, b) else np.maximum(a, b)


def fmin(a: Any, b: Any) -> Any:
    """Elementwise minimum."""
    return ca.fmin(a, b) if is_symbolic(a, b) else np.minimum(a, b)


def clip(x: Any, lo: Any, hi: Any) -> Any:
    """Clip ``x`` to ``[lo, hi]``."""
    return fmin(fmax(x, lo), hi)


def if_else(cond: Any, a: Any, b: Any) -> Any:
    """``a`` where ``cond`` else ``b``; both branches are always evaluated."""
    if is_symbolic(cond, a, b):
        return ca.if_else(cond, a, b)
    return np.where(cond, a, b)


def fabs(x: Any) -> Any:
    """Absolute value."""
    return ca.fabs(x) if is_symbolic(x) else np.abs(x)


def sign(x: Any) -> Any:
    """Sign (-1, 0, 1)."""
    return ca.sign(x) if is_symbolic(x) else np.sign(x)

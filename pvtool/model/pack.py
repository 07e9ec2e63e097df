"""Flatten parameter dataclasses to vectors and back, numerically or symbolically.

The compiled engine takes every numeric parameter as a function *input*, so that a new
payload, gain or identified flow table does not change the generated code. ``flatten``
lists the numbers of a (nested) frozen dataclass in a fixed order, ``unflatten`` puts a
vector (numbers or CasADi SX/MX elements) back into the same structure. Strings are
structure, not numbers, and are kept as they are.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np


@functools.cache
def _field_names(cls: type) -> tuple[str, ...] | None:
    """Field names of a dataclass type, None for other types (cached per type: the
    engine flattens the parameters of every run)."""
    if dataclasses.is_dataclass(cls):
        return tuple(f.name for f in dataclasses.fields(cls))
    return None


def _walk(obj: Any, prefix: str, out: list[tuple[str, Any]]) -> None:
    names = _field_names(type(obj))
    if names is not None:
        for name in names:
            _walk(getattr(obj, name), f"{prefix}{name}.", out)
    elif isinstance(obj, tuple):
        for i, v in enumerate(obj):
            _walk(v, f"{prefix}{i}.", out)
    elif isinstance(obj, str):
        return
    else:
        out.append((prefix[:-1], obj))


def flatten(obj: Any) -> tuple[tuple[str, ...], np.ndarray]:
    """Names and values of every number in ``obj`` (dataclasses, tuples, floats)."""
    out: list[tuple[str, Any]] = []
    _walk(obj, "", out)
    return tuple(n for n, _ in out), np.array([float(v) for _, v in out], dtype=float)


def leaves(obj: Any) -> list[Any]:
    """The numbers (or symbols) of ``obj`` in ``flatten`` order, as they are."""
    out: list[tuple[str, Any]] = []
    _walk(obj, "", out)
    return [v for _, v in out]


def _rebuild(obj: Any, values: Sequence[Any], pos: list[int]) -> Any:
    if dataclasses.is_dataclass(obj):
        changes = {f.name: _rebuild(getattr(obj, f.name), values, pos)
                   for f in dataclasses.fields(obj)}
        return dataclasses.replace(obj, **changes)
    if isinstance(obj, tuple):
        return tuple(_rebuild(v, values, pos) for v in obj)
    if isinstance(obj, str):
        return obj
    value = values[pos[0]]
    pos[0] += 1
    return value


def unflatten(template: Any, values: Any) -> Any:
    """Copy of ``template`` with its numbers replaced, in ``flatten`` order, by ``values``.

    ``values`` may be a numpy array or a CasADi SX/MX column; its elements are used as
    they are (numbers or symbols).
    """
    n = len(leaves(template))
    if isinstance(values, ca.SX | ca.MX):
        items = [values[i] for i in range(values.numel())]
    else:
        items = list(np.asarray(values, dtype=float).ravel())
    if len(items) != n:
        raise ValueError(f"expected {n} values, got {len(items)}")
    pos = [0]
    return _rebuild(template, items, pos)


def symbolic(template: Any, name: str) -> tuple[Any, ca.SX]:
    """An SX vector of the size of ``template`` and the template rebuilt from it."""
    n = len(leaves(template))
    sym = ca.SX.sym(name, n)
    return unflatten(template, sym), sym

"""The identified quantities by name, and what is known of each.

:class:`ParameterSet` names them once: the bulk modulus ``beta`` (Pa), the entrained air
``alpha0`` (-, by volume at 1 atm; docs/EQUATIONS.md, "Beyond the paper"), and per valve
its deadband (V) and its flow table ``K`` over the rig's opening grid (m^3/s/sqrt(Pa),
``K[0] = 0`` included). One shape holds whatever is known per quantity: the values of
stage 1 and of stage 2 (``ParameterSet[float]``), their standard errors and statuses,
and the final :class:`Estimate` of each (value, standard error, nominal value, status,
95 % interval), from which the summary, the model file and the export are written. Only
the pressure model orders them into a vector
(:class:`~pvtool.identify.estimation.pressure_model.Layout`).

A status says what a standard error means (docs/identification.md, "Uncertainty"):
``estimated`` (determined by the data), ``at bound`` (pinned at a bound of stage 2's fit:
no standard error), ``not determined`` (no information, or frozen without a variance),
``from stage 1`` (kept at its stage-1 value, with stage 1's scaled standard error) and
``nominal`` (a deadband stage 1 left at its nominal value, with the design range's).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from pvtool.model.params import Rig

T = TypeVar("T")
U = TypeVar("U")

ESTIMATED, AT_BOUND, NOT_DETERMINED = "estimated", "at bound", "not determined"
FROM_STAGE1, NOMINAL = "from stage 1", "nominal"
#: Every status, and those that carry a standard error and an interval (the others print
#: their status, never "+- 0").
STATUSES = (ESTIMATED, AT_BOUND, NOT_DETERMINED, FROM_STAGE1, NOMINAL)
WITH_STDERR = (ESTIMATED, FROM_STAGE1, NOMINAL)

#: Two-sided 95 % quantile of the normal distribution: intervals are value +- Z95 SE.
Z95 = 1.959964


@dataclass(frozen=True)
class ParameterSet(Generic[T]):
    """One entry of type ``T`` per identified quantity (module docstring): ``beta``,
    ``alpha0``, per valve ``deadbands[i]`` and its table ``K[i]`` (one entry per knot of
    the valve's opening grid, ``K[i][0]`` the knot at the deadband)."""

    beta: T
    alpha0: T
    deadbands: tuple[T, ...]
    K: tuple[tuple[T, ...], ...]

    @staticmethod
    def of_rig(rig: Rig) -> ParameterSet[float]:
        """The values of ``rig`` (Pa, -, V, m^3/s/sqrt(Pa))."""
        return ParameterSet(beta=float(rig.fluid.beta), alpha0=float(rig.fluid.alpha0),
                            deadbands=tuple(float(v.deadband) for v in rig.valves),
                            K=tuple(tuple(float(k) for k in v.K) for v in rig.valves))

    def entries(self) -> list[T]:
        """Every entry: beta, alpha0, the deadbands, then each valve's table."""
        return [self.beta, self.alpha0, *self.deadbands, *(k for Ki in self.K for k in Ki)]

    def map(self, f: Callable[[T], U]) -> ParameterSet[U]:
        """``f`` of every entry, in the same shape."""
        return ParameterSet(beta=f(self.beta), alpha0=f(self.alpha0),
                            deadbands=tuple(f(d) for d in self.deadbands),
                            K=tuple(tuple(f(k) for k in Ki) for Ki in self.K))

    def zip(self, other: ParameterSet[U], f: Callable[[T, U], Any]) -> ParameterSet[Any]:
        """``f`` of the entries of ``self`` and ``other`` side by side, in the same
        shape."""
        return ParameterSet(
            beta=f(self.beta, other.beta), alpha0=f(self.alpha0, other.alpha0),
            deadbands=tuple(f(a, b) for a, b in zip(self.deadbands, other.deadbands,
                                                    strict=True)),
            K=tuple(tuple(f(a, b) for a, b in zip(Ka, Kb, strict=True))
                    for Ka, Kb in zip(self.K, other.K, strict=True)))

    def on_rig(self, rig: Rig) -> Rig:
        """``rig`` with these values (a ``ParameterSet[float]``) for beta, alpha0, the
        deadbands and the tables."""
        valves = tuple(dataclasses.replace(v, deadband=float(db), K=tuple(float(k) for k in K))
                       for v, db, K in zip(rig.valves, self.deadbands, self.K, strict=True))
        fluid = dataclasses.replace(rig.fluid, beta=float(self.beta),
                                    alpha0=float(self.alpha0))
        return dataclasses.replace(rig, fluid=fluid, valves=valves)


def ci95(value: float | None, stderr: float | None) -> tuple[float, float] | None:
    """The 95 % interval ``value +- Z95 stderr``, or None without a standard error."""
    if value is None or stderr is None or not math.isfinite(stderr):
        return None
    return (float(value - Z95 * stderr), float(value + Z95 * stderr))


@dataclass(frozen=True)
class Estimate:
    """What is known of one quantity: its value and standard error (None: not
    estimated), the nominal value, whether it was identified (else the nominal value is
    used), its status (:data:`STATUSES`, None for a table knot not identified; a standard
    error only in :data:`WITH_STDERR`) and its 95 % interval (:func:`ci95` of the robust
    standard error; None without one or in a file written before intervals existed)."""

    value: float | None
    stderr: float | None
    nominal: float | None
    identified: bool
    status: str | None = ESTIMATED
    ci95: tuple[float, float] | None = None

    def text(self, fmt: str = ".3f", scale: float = 1.0) -> str:
        """``value +- stderr`` (``(from stage 1)`` / ``(nominal)`` after it for those
        statuses) or ``value (at bound)`` / ``(not determined)``."""
        v = f"{self.value * scale:{fmt}}" if self.value is not None else "-"
        if self.status not in WITH_STDERR or not self.stderr:  # never "+- 0"
            return f"{v} ({self.status if self.status != ESTIMATED else NOT_DETERMINED})"
        return f"{v} +- {self.stderr * scale:.2g}" + (
            f" ({self.status})" if self.status != ESTIMATED else "")


def status_of(stderr: float | None, status: str | None) -> str:
    """The status of an estimate read from a file: ``status`` when recorded, else
    (files without it) not determined for a zero standard error."""
    if status is not None:
        return status
    return NOT_DETERMINED if stderr == 0.0 else ESTIMATED

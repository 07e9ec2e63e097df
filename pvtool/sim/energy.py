"""Where the energy goes: the energy terms of a run, per phase, and the balance they close.

The plant integrates every power of :func:`pvtool.model.plant.energy_powers` as a state
(:data:`pvtool.model.plant.QUADRATURES`), so the terms here are differences of those
cumulative columns of the run frame, not a second integration of sampled signals; they
balance exactly (up to the RK4 error of the states):

    E_supply = W_mech + E_thr1 + ... + E_thr5 + E_thr_check + E_compw - E_tank

(supply energy = mechanical work on the load + throttling loss of each valve and of the
check valves + compression work stored in the fluid - the tank pressure's share
E_tank = Pt (Vin1 - Vin2) of the chambers' work on their net inflow: the supply energy
counts from Pt, the chambers' work from 0 Pa gauge; E_tank is 0 with Pt = 0). A frame
without ``E_tank`` (a run file of pvtool before it) counts it as 0. The regeneration volume (flow
through the cross-port valve v3) and the potential energy of boom and payload are shown
with them; they are not further terms of the balance (the potential energy is part of
``W_mech``, which also covers kinetic energy, damping and friction).

Phases, from the desired velocity ``qd_d`` of the controller's log: ``raise``
(qd_d > 0), ``lower`` (qd_d < 0), ``hold`` (qd_d = 0). A frame without ``qd_d`` (an
open-loop run) has the whole run only. Each period's increment is counted in the phase
of the period's start.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from pvtool.sim.results import THROTTLING, Columns, column

#: Phases of a move, in report order (``run``: the whole run).
PHASES = ("raise", "hold", "lower")

#: Cumulative frame columns whose increments are the phase's terms.
_CUMULATIVE = ("E_supply", "E_ls_anticipated", "W_mech", *THROTTLING, "E_compw", "E_tank",
               "E_pot")
#: The frame columns :func:`energy_breakdown` reads.
FRAME_COLUMNS = ("t", "qd_d", "Qv3", *_CUMULATIVE)


def _e(unit: str, doc: str) -> Any:
    return field(metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class PhaseEnergy:
    """Energy terms of one phase of a run (``phase``: raise, hold, lower or run), J unless
    stated."""

    phase: str = field(metadata={"unit": "", "doc": "raise, hold, lower or run"})
    duration: float = _e("s", "time in the phase")
    E_supply: float = _e("J", "supply energy, integral of (Pp - Pt) Qs")
    E_ls_anticipated: float = _e("J", "the paper's anticipated load-sensing energy")
    W_mech: float = _e("J", "mechanical work on the load, integral of PL x' qd")
    E_thr1: float = _e("J", "throttling loss of v1 (head -> tank)")
    E_thr2: float = _e("J", "throttling loss of v2 (supply -> head)")
    E_thr3: float = _e("J", "throttling loss of v3 (cross-port)")
    E_thr4: float = _e("J", "throttling loss of v4 (supply -> rod)")
    E_thr5: float = _e("J", "throttling loss of v5 (rod -> tank)")
    E_thr_check: float = _e("J", "throttling loss of the anti-cavitation check valves")
    E_compw: float = _e("J", "compression work stored in the fluid")
    V_regen: float = _e("m^3", "volume through the cross-port valve v3 (regeneration)")
    dE_pot: float = _e("J", "change of the potential energy of boom and payload "
                            "(negative: released by a lowering load)")
    E_tank: float = field(default=0.0, metadata={
        "unit": "J", "doc": "the tank pressure's share of the chambers' work, Pt (Vin1 - "
                            "Vin2) (0 with Pt = 0 and in metrics.json files without it)"})

    @property
    def E_thr(self) -> float:
        """Throttling loss of all valves and the check valves (J)."""
        return sum(getattr(self, k) for k in THROTTLING)

    @property
    def residual(self) -> float:
        """E_supply - (W_mech + E_thr + E_compw - E_tank) (J): zero when the balance
        closes."""
        return self.E_supply - (self.W_mech + self.E_thr + self.E_compw - self.E_tank)

    def to_dict(self) -> dict[str, Any]:
        """All fields, for metrics.json."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PhaseEnergy:
        """From :meth:`to_dict` output (unknown keys ignored)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def phase_names(frame: Columns) -> np.ndarray:
    """Phase of each row (:data:`PHASES`) from the desired velocity ``qd_d``."""
    qd_d = column(frame, "qd_d")
    return np.where(qd_d > 0.0, "raise", np.where(qd_d < 0.0, "lower", "hold"))


def _rows(mask: np.ndarray) -> np.ndarray | slice:
    """``mask`` as a slice when its rows are one contiguous run (summing a slice reads
    the same numbers in the same order as summing the masked copy, without the copy)."""
    a = int(np.argmax(mask))
    b = len(mask) - int(np.argmax(mask[::-1]))
    return slice(a, b) if mask[a:b].all() else mask


def energy_breakdown(frame: Columns, dt: float | None = None,
                     phases: bool = True) -> tuple[PhaseEnergy, ...]:
    """The energy terms of the whole run (phase ``run``) and of each phase present
    (:class:`PhaseEnergy`, in the order of :data:`PHASES`; not with ``phases`` False),
    from the frame's cumulative columns (module docstring); ``dt`` (s) is the median
    step of its ``t`` when the caller has it."""
    t = column(frame, "t")
    if dt is None:
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    zero = np.zeros(len(t))
    inc = {k: np.diff(column(frame, k) if k in frame else zero) for k in _CUMULATIVE}
    regen = np.abs(column(frame, "Qv3")[:-1]) * dt
    masks: list[tuple[str, int, np.ndarray | slice]] = [("run", len(t) - 1, slice(None))]
    if phases and "qd_d" in frame:  # the rows of phase_names, without its strings
        qd_d = column(frame, "qd_d")[:-1]
        up, down = qd_d > 0.0, qd_d < 0.0
        phase = {"raise": up, "hold": ~(up | down), "lower": down}
        masks += [(ph, int(phase[ph].sum()), _rows(phase[ph])) for ph in PHASES
                  if np.any(phase[ph])]
    out = []
    for ph, n, m in masks:
        terms = {k: float(inc[k][m].sum()) for k in _CUMULATIVE if k != "E_pot"}
        out.append(PhaseEnergy(phase=ph, duration=float(n * dt), **terms,
                               V_regen=float(regen[m].sum()),
                               dE_pot=float(inc["E_pot"][m].sum())))
    return tuple(out)


def balance_error(run: PhaseEnergy) -> float:
    """Relative residual of the energy balance, |residual| / E_supply (or over the sum of
    the terms' magnitudes when the supply delivered nothing)."""
    scale = abs(run.E_supply)
    if scale <= 0.0:
        scale = abs(run.W_mech) + abs(run.E_thr) + abs(run.E_compw)
    return abs(run.residual) / scale if scale > 0 else 0.0

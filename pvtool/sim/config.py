"""The closed-loop engine's settings (:class:`SimConfig`), in a module of their own beside
:mod:`pvtool.sim.engine`, which imports them (``pvtool.sim.engine.SimConfig`` is the same
class)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimConfig:
    """Engine settings.

    ``dt`` control period (s); ``substeps`` RK4 steps per period; ``chunk`` periods per
    compiled call; ``compile`` with the C compiler. With ``adaptive``, each period picks
    the smallest count in ``substep_options`` whose step keeps |lambda h| below
    ``stability`` for the plant's stiffness bound lambda
    (:meth:`~pvtool.model.plant.Plant.stiffness_bound`; RK4 is stable up to 2.78),
    so quiet periods cost one or two RK4 steps and stiff ones get as many as they need.
    With ``loop`` (and ``compile``) a chunk is a C loop over the compiled period
    function (:mod:`pvtool.sim.loop`, the same results bit for bit); without it the
    unrolled chain of :func:`repeat_periods` is compiled.
    """

    dt: float = 1.0e-3
    substeps: int = 10
    adaptive: bool = True
    stability: float = 1.0
    substep_options: tuple[int, ...] = (1, 2, 3, 4, 6, 10, 16, 25, 40)
    chunk: int = 1000
    compile: bool = True
    loop: bool = True
